//! One module per subcommand, each with its argument struct and a `run`.

pub mod compare;
pub mod config;
pub mod demo;
pub mod franka_emulator;
pub mod gripper;
pub mod kortex_emulator;
pub mod latency;
pub mod model;
pub mod plot;
pub mod push;
pub mod record;
pub mod replay;
pub mod robot;
pub mod ros2;
pub mod set;
pub mod sim;
pub mod sim_batch;
pub mod status;
pub mod swap_hal;
pub mod up;
pub mod view;
pub mod wire;

use anyhow::{Result, bail};

/// Parse a comma-separated list of numbers; `name` is the argument's name in
/// the error.
pub fn parse_vector(name: &str, s: &str) -> Result<Vec<f64>> {
    let mut out = Vec::new();
    for (i, part) in s.split(',').enumerate() {
        let part = part.trim();
        match part.parse::<f64>() {
            Ok(v) if v.is_finite() => out.push(v),
            Ok(v) => bail!("argument '{name}' has non-finite value {v} at index {i}"),
            Err(_) => bail!(
                "argument '{name}': '{part}' at index {i} is not a number (expected comma-separated numbers)"
            ),
        }
    }
    Ok(out)
}
