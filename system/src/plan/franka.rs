//! A `--hal franka-emulated` plan: `pliant franka-emulator --plant
//! iceoryx2` in front of the plant on an ephemeral loopback port, which it
//! writes to a ports file the HAL's options are made from.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

use super::SystemOptions;
use crate::supervise::ProcessSpec;

/// Name of the emulator process in a `--hal franka-emulated` plan.
pub const FRANKA_EMULATOR: &str = "franka-emulator";

/// The `--ports-file` a `franka-emulated` plan's emulator writes.
pub fn franka_ports_file(scratch: &Path) -> PathBuf {
    scratch.join("franka-ports")
}

/// The ports a Franka emulator serves on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrankaPorts {
    /// The arm's TCP command port.
    pub tcp: u16,
    /// The hand's TCP port; None: the emulator serves no hand.
    pub gripper: Option<u16>,
}

/// Parses the emulator's `--ports-file` (`tcp=P`, then `gripper=G` when it
/// serves a hand), one per line.
pub fn parse_franka_port(text: &str) -> Result<FrankaPorts> {
    let mut tcp = None;
    let mut gripper = None;
    for line in text.lines().map(str::trim).filter(|l| !l.is_empty()) {
        match line.split_once('=') {
            Some(("tcp", v)) => tcp = Some(v.parse::<u16>().context("ports file: tcp")?),
            Some(("gripper", v)) => {
                gripper = Some(v.parse::<u16>().context("ports file: gripper")?)
            }
            _ => bail!("ports file: '{line}' is not tcp=P or gripper=G"),
        }
    }
    match tcp {
        Some(tcp) => Ok(FrankaPorts { tcp, gripper }),
        None => bail!("ports file: no tcp=P line in '{}'", text.trim()),
    }
}

/// Waits up to `timeout` for the emulator's ports file; `alive` is asked
/// between reads so that an emulator that died is an error at once.
pub fn wait_for_franka_port(
    path: &Path,
    timeout: Duration,
    mut alive: impl FnMut() -> Result<()>,
) -> Result<FrankaPorts> {
    let end = Instant::now() + timeout;
    loop {
        // The emulator renames a complete file into place: present = whole.
        if let Ok(text) = std::fs::read_to_string(path) {
            return parse_franka_port(&text);
        }
        alive()?;
        if Instant::now() > end {
            bail!(
                "the franka emulator wrote no ports file ({}) within {timeout:?}",
                path.display()
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Name of the hand's node process (`pliant gripper serve`).
pub const GRIPPER_NODE: &str = "gripper";

/// `pliant gripper serve` for the emulated hand on loopback `port`, in the
/// namespace of `robot`.
pub fn gripper_node_spec(robot: &node::TargetArgs, port: u16) -> Result<ProcessSpec> {
    let mut args: Vec<String> = ["gripper", "serve", "--address", "127.0.0.1", "--port"]
        .map(String::from)
        .to_vec();
    args.push(port.to_string());
    args.extend(robot.to_args());
    Ok(ProcessSpec {
        name: GRIPPER_NODE.to_string(),
        program: std::env::current_exe()?,
        args,
    })
}

/// `hal` options that select the franka backend at the emulator's port.
/// The emulated arm's reflexes are cleared when a HAL starts (a restarted
/// HAL recovers what stopped its predecessor; the reflex is in its log).
pub fn franka_hal_args(tcp: u16) -> Vec<String> {
    vec![
        "--address".into(),
        "127.0.0.1".into(),
        "--franka-port".into(),
        tcp.to_string(),
        "--franka-recover".into(),
    ]
}

/// The emulator process in front of the plant of `opts` (an ephemeral
/// port written to [`franka_ports_file`] in `scratch`; `plant_config`:
/// the sim-plant TOML, for the friction and stiffness it compensates).
pub fn franka_emulator_spec(
    opts: &SystemOptions,
    scratch: &Path,
    plant_config: Option<&Path>,
) -> Result<ProcessSpec> {
    // 100 periods without a command before the reflex, not the default
    // 20: a whole system on a shared machine (CI's 2 CPUs, a test beside
    // it) must not stop on the emulator's rule, which is its own (Franka
    // does not publish the robot's); `pliant franka-emulator` keeps 20.
    let mut args: Vec<String> = [
        FRANKA_EMULATOR,
        "--plant",
        "iceoryx2",
        "--port",
        "0",
        "--max-missed",
        "100",
    ]
    .map(String::from)
    .to_vec();
    // The hand the package declares (`[gripper]`), on any free port:
    // systems side by side on one loopback address.
    let hand = opts
        .robot
        .package()
        .ok()
        .and_then(|p| p.gripper)
        .is_some_and(|g| g.kind == robots::GripperKind::FrankaHand);
    if hand {
        args.extend(["--gripper-port".into(), "0".into()]);
    } else {
        args.push("--no-gripper".into());
    }
    args.push("--ports-file".into());
    args.push(franka_ports_file(scratch).display().to_string());
    args.extend(opts.robot.to_args());
    if let Some(file) = plant_config {
        args.push("--plant-config".into());
        args.push(file.display().to_string());
    }
    Ok(ProcessSpec {
        name: FRANKA_EMULATOR.to_string(),
        program: std::env::current_exe()?,
        args,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ports_file_parses_and_names_what_is_wrong() {
        let p = parse_franka_port("tcp=4100\n").unwrap();
        assert_eq!((p.tcp, p.gripper), (4100, None));
        let p = parse_franka_port("tcp=4100\ngripper=4101\n").unwrap();
        assert_eq!((p.tcp, p.gripper), (4100, Some(4101)));
        let e = parse_franka_port("udp=1").unwrap_err().to_string();
        assert!(e.contains("'udp=1'"), "{e}");
        let e = parse_franka_port("gripper=1").unwrap_err().to_string();
        assert!(e.contains("no tcp=P"), "{e}");
        let e = format!("{:#}", parse_franka_port("tcp=70000").unwrap_err());
        assert!(e.contains("tcp"), "{e}");
    }
}
