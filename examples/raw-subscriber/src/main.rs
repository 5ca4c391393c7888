//! Prints the controller status of a running Pliant system: state, HAL
//! instance, q_n and tau_task of N consecutive samples. It uses nothing but
//! the `wire` crate: the service table (`wire::service`) names the service
//! and its settings, `wire::ipc` opens it, `wire::Status` is the sample.
//!
//! ```text
//! raw-subscriber [--ns NAME] [--samples N] [--timeout S] [--iceoryx2-prefix PREFIX]
//! ```
//! The prefix defaults to `PLIANT_IOX2_PREFIX`, as for every Pliant process.

#![forbid(unsafe_code)]

use std::process::ExitCode;
use std::time::{Duration, Instant};

use wire::ipc::{self, Receiver};
use wire::service::{self, Buffer, Namespace};
use wire::{ControllerState, Status};

/// What the command line asked for.
struct Args {
    ns: String,
    prefix: Option<String>,
    samples: u64,
    timeout: Duration,
}

const USAGE: &str =
    "usage: raw-subscriber [--ns NAME] [--samples N] [--timeout S] [--iceoryx2-prefix PREFIX]";

fn parse() -> Result<Args, String> {
    let mut a = Args {
        ns: "gen3".into(),
        prefix: std::env::var("PLIANT_IOX2_PREFIX").ok(),
        samples: 10,
        timeout: Duration::from_secs(10),
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || {
            it.next()
                .ok_or_else(|| format!("{flag} needs a value\n{USAGE}"))
        };
        match flag.as_str() {
            "--ns" => a.ns = value()?,
            "--iceoryx2-prefix" => a.prefix = Some(value()?),
            "--samples" => {
                let v = value()?;
                a.samples = v
                    .parse()
                    .ok()
                    .filter(|n| (1..=1_000_000).contains(n))
                    .ok_or(format!(
                        "--samples {v:?}: an integer in 1..=1000000 is accepted"
                    ))?;
            }
            "--timeout" => {
                let v = value()?;
                let s: u64 = v
                    .parse()
                    .ok()
                    .filter(|s| (1..=3600).contains(s))
                    .ok_or(format!(
                        "--timeout {v:?}: whole seconds in 1..=3600 are accepted"
                    ))?;
                a.timeout = Duration::from_secs(s);
            }
            "-h" | "--help" => return Err(USAGE.into()),
            other => return Err(format!("unknown argument {other:?}\n{USAGE}")),
        }
    }
    Ok(a)
}

fn state_name(s: &Status) -> &'static str {
    match s.controller_state() {
        Ok(ControllerState::WaitingForSensors) => "waiting_for_sensors",
        Ok(ControllerState::Running) => "running",
        Ok(ControllerState::SensorsLost) => "sensors_lost",
        Ok(ControllerState::Fault) => "fault",
        Err(_) => "invalid",
    }
}

fn list(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| format!("{x:.4}")).collect();
    format!("[{}]", items.join(","))
}

fn run(a: Args) -> Result<(), String> {
    let robot = Namespace::new(&a.ns).map_err(|e| format!("--ns: {e}"))?;
    // The same config every Pliant process builds: iceoryx2's defaults,
    // with the prefix that separates one system from another.
    let mut config = ipc::config(None).map_err(|e| e.to_string())?;
    if let Some(p) = &a.prefix {
        ipc::set_prefix(&mut config, p).map_err(|e| format!("--iceoryx2-prefix: {e}"))?;
    }
    let node = ipc::open_node("raw-subscriber", &config).map_err(|e| e.to_string())?;
    // The service table gives name, sample type and queue settings; opening
    // with other settings would be refused by iceoryx2.
    let spec = service::status(&robot);
    let status =
        Receiver::<Status>::create(&node, &spec, Buffer::All).map_err(|e| e.to_string())?;
    let end = Instant::now() + a.timeout;
    let mut seen = 0;
    while seen < a.samples {
        status.drain_events().map_err(|e| e.to_string())?;
        while let Some(s) = status.take_next().map_err(|e| e.to_string())? {
            println!(
                "seq={} state={} n_joints={} hal=0x{:016x} q_n={} tau_task={}",
                s.seq,
                state_name(&s),
                s.n_joints,
                s.hal_instance_id,
                list(s.q_n()),
                list(s.tau_task())
            );
            seen += 1;
            if seen == a.samples {
                break;
            }
        }
        if seen < a.samples {
            if Instant::now() > end {
                return Err(format!(
                    "{seen} of {} status samples on {} within {:?}: is a Pliant system running in namespace '{}' (and prefix {:?})?",
                    a.samples,
                    spec.name,
                    a.timeout,
                    a.ns,
                    a.prefix.as_deref().unwrap_or("iceoryx2 default")
                ));
            }
            status
                .wait_event(Duration::from_millis(50))
                .map_err(|e| e.to_string())?;
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    match parse().and_then(run) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("raw-subscriber: error: {e}");
            ExitCode::from(1)
        }
    }
}
