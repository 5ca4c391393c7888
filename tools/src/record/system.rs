//! What a recording stores about the system it came from: each loop
//! process's command line and configuration file, read from the running
//! processes themselves (iceoryx2 names each node `<role>@<ns>` and knows
//! its process id), so `pliant record` needs no configuration of its own
//! and `pliant replay` starts the same system.

use anyhow::Result;
use wire::iceoryx2::node::{Node, NodeState, NodeView};
use wire::iceoryx2::prelude::CallbackProgression;
use wire::ipc::Service;

use system::TargetArgs;

pub use recording::system::{METADATA_NAME, ProcessInfo, SYSTEM_ATTACHMENT, SystemInfo};

/// The loop processes' roles.
const ROLES: [&str; 3] = ["sim-plant", "hal", "controller"];

fn cmdline(pid: u32) -> Vec<String> {
    std::fs::read(format!("/proc/{pid}/cmdline"))
        .map(|b| {
            b.split(|&c| c == 0)
                .filter(|a| !a.is_empty())
                .skip(1)
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect()
        })
        .unwrap_or_default()
}

/// Finds the loop processes of `robot`'s namespace and reads their command
/// lines and configuration files; the joints come from the package they
/// run (else `robot`'s).
pub fn capture(robot: &TargetArgs) -> Result<SystemInfo> {
    let ns = robot.namespace()?;
    let cfg = robot.iceoryx2()?;
    let suffix = format!("@{}", ns.as_str());
    let mut processes = Vec::new();
    Node::<Service>::list(&cfg, |state| {
        if let NodeState::Alive(v) = &state
            && let Some(d) = v.details()
            && let Some(role) = d.name().to_string().strip_suffix(&suffix)
            && ROLES.contains(&role)
            && let Ok(pid) = v.id().pid::<Service>()
        {
            let pid = pid.value() as u32;
            let args = cmdline(pid);
            let mut p = ProcessInfo {
                role: role.to_string(),
                pid,
                args,
                config: None,
            };
            p.config = p
                .arg("--config")
                .and_then(|f| std::fs::read_to_string(f).ok());
            processes.push(p);
        }
        CallbackProgression::Continue
    })?;
    processes.sort_by_key(|p| ROLES.iter().position(|r| *r == p.role));
    let package_arg = processes
        .iter()
        .find_map(|p| p.arg("--robot").map(str::to_string))
        .unwrap_or_else(|| robot.robot.clone());
    let pkg = robots::Package::resolve(&package_arg)?;
    let model = system::config::package_model(&pkg)?;
    let timing = processes
        .iter()
        .find(|p| p.role == "hal")
        .and_then(|p| p.arg("--timing").map(str::to_string));
    Ok(SystemInfo {
        robot: package_arg,
        ns: ns.as_str().to_string(),
        joints: model.joints().iter().map(|j| j.name.clone()).collect(),
        timing,
        processes,
    })
}
