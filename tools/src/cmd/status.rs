//! `pliant status`: the live processes and services of a namespace
//! ([`system::status`]).

use std::process::ExitCode;
use std::time::Duration;

use anyhow::Result;
use clap::Args;
use wire::{BackendKind, ControlMode, ControllerState};

use system::TargetArgs;

/// `pliant status`.
#[derive(Debug, Args)]
pub struct StatusArgs {
    #[command(flatten)]
    robot: TargetArgs,
}

/// Run `pliant status`: exit 0 when the namespace has live processes, 1 when none.
pub fn run(a: StatusArgs) -> ExitCode {
    match status(&a) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn status(a: &StatusArgs) -> Result<bool> {
    let listing = system::status::list(&a.robot)?;
    println!("robot '{}'", listing.ns.as_str());
    println!("processes:");
    if listing.processes.is_empty() {
        println!("  none");
    }
    for (role, alive) in &listing.processes {
        println!(
            "  {role:<12} {}",
            if *alive {
                "alive"
            } else {
                "dead (stale resources; removed at the next start)"
            }
        );
    }
    println!("services:");
    for (name, exists) in &listing.services {
        println!("  {:<40} {}", name, if *exists { "up" } else { "-" });
    }
    let live = listing.live();
    if live {
        match system::status::controller_status(&a.robot, Duration::from_millis(500))? {
            Some(s) => {
                let state = ControllerState::from_code("status", s.state)
                    .map(|x| format!("{x:?}"))
                    .unwrap_or_else(|e| e.to_string());
                let mode = ControlMode::from_code("status", s.mode)
                    .map(|x| format!("{x:?}"))
                    .unwrap_or_else(|e| e.to_string());
                let backend = BackendKind::from_code("status", s.backend_kind)
                    .map(|x| x.as_str().to_string())
                    .unwrap_or_else(|e| e.to_string());
                println!(
                    "controller: {state}, {mode} mode, {} commands, t = {:.3} s, HAL {:x} ({backend}), last compute {:.2} µs",
                    s.commands,
                    s.device_time_ns as f64 * 1e-9,
                    s.hal_instance_id,
                    s.compute_ns as f64 * 1e-3
                );
            }
            None => println!("controller: no status within 500 ms"),
        }
        if let Some(g) = system::status::gripper_state(&a.robot, Duration::from_millis(500))? {
            println!(
                "gripper: width {:.4} m of {:.4} m, {}, {:.0} K, hand {}",
                g.width,
                g.max_width,
                if g.is_grasped == 1 {
                    "holding an object"
                } else {
                    "not grasped"
                },
                g.temperature,
                g.address().unwrap_or("?")
            );
        }
    }
    Ok(live)
}
