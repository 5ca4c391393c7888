//! Live configuration from the tool side: `pliant set gains KEY=VALUE...`,
//! `pliant set law NAME` and `pliant config show --live`.
//!
//! `KEY` is a key of the `[controller]` table as a file writes it, dotted
//! (`gains.kp`, `null_space.stiffness`, `trajectory.enabled`), with or
//! without the `controller.` in front; the eight gain matrices may be named
//! alone (`kp` is `gains.kp`). `VALUE` is a TOML value: `30`, `[30, 30, 20]`,
//! `true`, `"task"`. The change is checked here first, by the loader a
//! system file goes through ([`system::config::load_str_over`]) over what
//! the controller runs now, so a refused change is refused with a file's
//! message before anything is sent; the controller checks again (its law is
//! built by the same validation) and takes it over at a period boundary.

use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use controller::ControllerConfig;
use model::Model;
use wire::ipc::{Receiver, Sender};
use wire::service::{self, Buffer};
use wire::{ConfigReply, ConfigRequest, Status};

use system::client::Client;
use system::config::{self, SystemConfig};

/// The gain matrices that may be named without `gains.`.
pub const GAIN_NAMES: [&str; 8] = ["kp", "kd", "ks", "kr", "kl", "klp", "ktp", "ktd"];

/// Parses `KEY=VALUE` assignments into the `[controller]` keys to replace.
/// Errors name the assignment and what is accepted.
pub fn parse_assignments(pairs: &[String]) -> Result<toml::Table> {
    if pairs.is_empty() {
        bail!("no KEY=VALUE given: accepted one or more, e.g. kp=30 or null_space.stiffness=5");
    }
    let mut root = toml::Table::new();
    for pair in pairs {
        let Some((key, value)) = pair.split_once('=') else {
            bail!("{pair:?}: accepted KEY=VALUE, e.g. kp=30 or gains.kd=[2,2,2,2,1,1,1]");
        };
        let key = key.trim();
        let key = key.strip_prefix("controller.").unwrap_or(key);
        let path: Vec<&str> = if GAIN_NAMES.contains(&key) {
            vec!["gains", key]
        } else {
            key.split('.').collect()
        };
        if path.iter().any(|p| p.is_empty()) {
            bail!(
                "{pair:?}: the key {key:?} has an empty part; accepted a dotted key of [controller], e.g. gains.kp"
            );
        }
        let parsed: toml::Table = toml::from_str(&format!("v = {}", value.trim())).map_err(|_| {
            anyhow::anyhow!(
                "{pair:?}: {value:?} is not a TOML value; accepted a number, a [list], a [[matrix]], true/false or a \"string\""
            )
        })?;
        let value = parsed.get("v").cloned().expect("parsed 'v = ...'");
        let mut table = &mut root;
        for part in &path[..path.len() - 1] {
            let entry = table
                .entry(part.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            let toml::Value::Table(t) = entry else {
                bail!("{pair:?}: {part} is given a value and a key below it");
            };
            table = t;
        }
        let last = path[path.len() - 1];
        if table.contains_key(last) {
            bail!("{pair:?}: controller.{key} is given twice");
        }
        table.insert(last.to_string(), value);
    }
    Ok(root)
}

/// Checks `change` (keys of `[controller]`) over `live` the way a system
/// file is checked: merged over the robot package's configuration with the
/// running controller's table, validated against `model`. The error is the
/// file loader's message (key, value, accepted range), without a line.
pub fn precheck(
    change: &toml::Table,
    live: &ControllerConfig,
    package: &SystemConfig,
    model: &Model,
) -> Result<SystemConfig> {
    let mut base = package.clone();
    base.controller = live.clone();
    // The running system's period, whatever the package's plant says.
    base.plant.control_period = live.dt;
    let mut doc = toml::Table::new();
    doc.insert("controller".into(), toml::Value::Table(change.clone()));
    let text = toml::to_string(&doc)?;
    config::load_str_over(&text, "change", model, &base).map_err(|e| anyhow::anyhow!(e.message))
}

/// What the controller said to a change.
#[derive(Debug, Clone)]
pub enum ChangeAnswer {
    /// Taken; the reply carries the configuration now and the handover's figures.
    Accepted(Box<ConfigReply>),
    /// Refused; nothing changed. The controller's reason.
    Refused(String),
}

/// The live-configuration services from a tool's [`Client`].
pub trait LiveConfig {
    /// The configuration the controller runs now, as TOML.
    fn live_config(&self, timeout: Duration) -> Result<String>;
    /// Asks the controller to take `change` (keys of `[controller]`).
    fn change_config(&self, change: &toml::Table, timeout: Duration) -> Result<ChangeAnswer>;
}

impl LiveConfig for Client {
    fn live_config(&self, timeout: Duration) -> Result<String> {
        let r = config_request(self, ConfigRequest::SHOW, "", timeout)?;
        if !r.accepted() {
            bail!(
                "the controller refused to show its configuration: {}",
                r.text()?
            );
        }
        Ok(r.text()?.to_owned())
    }

    fn change_config(&self, change: &toml::Table, timeout: Duration) -> Result<ChangeAnswer> {
        let text = toml::to_string(change)?;
        let r = config_request(self, ConfigRequest::CHANGE, &text, timeout)?;
        Ok(if r.accepted() {
            ChangeAnswer::Accepted(r)
        } else {
            ChangeAnswer::Refused(r.text()?.to_owned())
        })
    }
}

/// Sends one configuration request and waits for its reply.
fn config_request(
    client: &Client,
    op: u32,
    text: &str,
    timeout: Duration,
) -> Result<Box<ConfigReply>> {
    let status =
        Receiver::<Status>::create(&client.node, &service::status(&client.ns), Buffer::Latest)?;
    // Subscribed before sending: the reply cannot be missed.
    let replies = Receiver::<ConfigReply>::create(
        &client.node,
        &service::config_reply(&client.ns),
        Buffer::All,
    )?;
    let tx = Sender::<ConfigRequest>::create(&client.node, &service::config_request(&client.ns))?;
    status.recv_timeout(timeout)?.with_context(|| {
        format!(
            "no controller is running for robot '{}' (no status within {timeout:?})",
            client.ns.as_str()
        )
    })?;
    let mut req = Box::new(ConfigRequest::new(op, text)?);
    req.seq = wire::monotonic_ns();
    req.stamp_ns = req.seq;
    req.client_id = u64::from(std::process::id()) << 32 ^ (req.seq & 0xffff_ffff);
    let end = Instant::now() + timeout;
    // The controller's subscriber may connect a moment after this
    // publisher: send until it is there (no history on this service).
    let mut sent = false;
    while Instant::now() < end {
        if !sent {
            tx.update_connections()?;
            if tx.subscriber_count() > 0 {
                tx.send(&req)?;
                sent = true;
            }
        }
        while let Some(r) = replies.take_next()? {
            if r.client_id == req.client_id && r.request_seq == req.seq {
                return Ok(Box::new(r));
            }
        }
        replies.wait_event(Duration::from_millis(20))?;
    }
    if !sent {
        bail!(
            "the controller of robot '{}' has no live configuration service (an older controller binary?)",
            client.ns.as_str()
        );
    }
    bail!(
        "the controller of robot '{}' did not answer within {timeout:?}",
        client.ns.as_str()
    )
}

/// The lines `pliant set gains|law` prints for an accepted change.
pub fn describe(reply: &ConfigReply) -> String {
    match reply.applied {
        ConfigReply::APPLIED => format!(
            "change accepted: applied at sensor sample {}\n\
             torque step across the change {:.4e} Nm, normal period-to-period step {:.4e} Nm \
             (largest over the {} periods before); blended over {} periods; command gap {:.4e} Nm\n",
            reply.sensor_seq,
            reply.tau_step_max,
            reply.tau_step_normal,
            reply.window_periods,
            reply.blend_periods,
            reply.tau_gap,
        ),
        _ => "change accepted: the controller is not running; the change takes effect at its next start\n"
            .to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pairs(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn assignments_become_controller_keys() {
        let t = parse_assignments(&pairs(&[
            "kp=30",
            "controller.gains.kd=[1,2,3]",
            "null_space.enabled=true",
            "hold=\"task\"",
        ]))
        .unwrap();
        assert_eq!(t["gains"]["kp"].as_integer(), Some(30));
        assert_eq!(t["gains"]["kd"].as_array().unwrap().len(), 3);
        assert_eq!(t["null_space"]["enabled"].as_bool(), Some(true));
        assert_eq!(t["hold"].as_str(), Some("task"));
    }

    #[test]
    fn bad_assignments_are_named() {
        for (bad, needle) in [
            ("kp", "KEY=VALUE"),
            ("kp=[1,", "not a TOML value"),
            ("gains..kp=1", "empty part"),
        ] {
            let e = parse_assignments(&pairs(&[bad])).unwrap_err().to_string();
            assert!(e.contains(needle), "{bad}: {e}");
        }
        let e = parse_assignments(&pairs(&["kp=1", "gains.kp=2"]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("twice"), "{e}");
        assert!(parse_assignments(&[]).is_err());
    }

    #[test]
    fn precheck_gives_the_file_loader_message() {
        let pkg = robots::Package::gen3();
        let model = config::package_model(&pkg).unwrap();
        let system = config::package_config(&pkg, &model).unwrap();
        let live = system.controller.clone();
        let ok = parse_assignments(&pairs(&["kp=30"])).unwrap();
        let c = precheck(&ok, &live, &system, &model).unwrap();
        assert_eq!(c.controller.gains.kp, controller::MatrixSpec::Scalar(30.0));
        let bad = parse_assignments(&pairs(&["kp=-1"])).unwrap();
        let e = precheck(&bad, &live, &system, &model)
            .unwrap_err()
            .to_string();
        assert!(e.contains("controller.gains.kp") && e.contains("-1"), "{e}");
        let unknown = parse_assignments(&pairs(&["gains.kpp=1"])).unwrap();
        let e = precheck(&unknown, &live, &system, &model)
            .unwrap_err()
            .to_string();
        assert!(e.contains("kpp"), "{e}");
        let law = parse_assignments(&pairs(&["law=\"pid\""])).unwrap();
        let e = precheck(&law, &live, &system, &model)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("controller.law") && e.contains("joint-impedance"),
            "{e}"
        );
    }
}
