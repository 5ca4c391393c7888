//! A `--hal kortex-emulated` plan: `pliant kortex-emulator --plant
//! iceoryx2` in front of the plant on ephemeral loopback ports, which it
//! writes to a ports file the HAL's options are made from.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

use super::SystemOptions;
use crate::supervise::ProcessSpec;

/// Name of the emulator process in a `--hal kortex-emulated` plan.
pub const KORTEX_EMULATOR: &str = "kortex-emulator";

/// The `--ports-file` a `kortex-emulated` plan's emulator writes.
pub fn ports_file(scratch: &Path) -> PathBuf {
    scratch.join("kortex-ports")
}

/// Parses an emulator `--ports-file` (`tcp=P udp=Q`): `(tcp, udp)` ports.
pub fn parse_ports(text: &str) -> Result<(u16, u16)> {
    let mut tcp = None;
    let mut udp = None;
    for word in text.split_whitespace() {
        match word.split_once('=') {
            Some(("tcp", v)) => tcp = Some(v.parse::<u16>().context("ports file: tcp")?),
            Some(("udp", v)) => udp = Some(v.parse::<u16>().context("ports file: udp")?),
            _ => bail!("ports file: unexpected word '{word}' (accepted: tcp=P udp=Q)"),
        }
    }
    match (tcp, udp) {
        (Some(t), Some(u)) => Ok((t, u)),
        _ => bail!("ports file: '{}' lacks tcp=P or udp=Q", text.trim()),
    }
}

/// Waits up to `timeout` for the emulator's ports file; `alive` is asked
/// between reads so that an emulator that died is an error at once.
pub fn wait_for_ports(
    path: &Path,
    timeout: Duration,
    mut alive: impl FnMut() -> Result<()>,
) -> Result<(u16, u16)> {
    let end = Instant::now() + timeout;
    loop {
        // The emulator renames a complete file into place: present = whole.
        if let Ok(text) = std::fs::read_to_string(path) {
            return parse_ports(&text);
        }
        alive()?;
        if Instant::now() > end {
            bail!(
                "the kortex emulator wrote no ports file ({}) within {timeout:?}",
                path.display()
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// `hal` options that select the kortex backend at the emulator's ports.
pub fn kortex_hal_args(tcp: u16, udp: u16) -> Vec<String> {
    vec![
        "--address".into(),
        "127.0.0.1".into(),
        "--kortex-tcp-port".into(),
        tcp.to_string(),
        "--kortex-udp-port".into(),
        udp.to_string(),
    ]
}

/// The emulator process in front of the plant of `opts` (ephemeral ports
/// written to [`ports_file`] in `scratch`; `plant_config`: the sim-plant
/// TOML, for the torque constants of torque mode).
pub fn emulator_spec(
    opts: &SystemOptions,
    scratch: &Path,
    plant_config: Option<&Path>,
) -> Result<ProcessSpec> {
    let mut args: Vec<String> = [
        KORTEX_EMULATOR,
        "--plant",
        "iceoryx2",
        "--tcp-port",
        "0",
        "--udp-port",
        "0",
        "--ports-file",
    ]
    .map(String::from)
    .to_vec();
    args.push(ports_file(scratch).display().to_string());
    args.extend(opts.robot.to_args());
    if let Some(file) = plant_config {
        args.push("--plant-config".into());
        args.push(file.display().to_string());
    }
    Ok(ProcessSpec {
        name: KORTEX_EMULATOR.to_string(),
        program: std::env::current_exe()?,
        args,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ports_file_parses_and_names_what_is_wrong() {
        assert_eq!(parse_ports("tcp=4100 udp=4101\n").unwrap(), (4100, 4101));
        assert_eq!(parse_ports("udp=2 tcp=1").unwrap(), (1, 2));
        let e = parse_ports("tcp=1").unwrap_err().to_string();
        assert!(e.contains("lacks"), "{e}");
        let e = format!("{:#}", parse_ports("tcp=70000 udp=1").unwrap_err());
        assert!(e.contains("tcp"), "{e}");
        let e = parse_ports("port=1").unwrap_err().to_string();
        assert!(e.contains("'port=1'"), "{e}");
    }
}
