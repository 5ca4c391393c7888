//! Which running system a process or a tool works in: the robot package,
//! the namespace of the services and the iceoryx2 settings. One type for
//! both: every process flattens it into its options ([`crate::CommonArgs`]),
//! every `pliant` subcommand that talks to a running system into its own.

use std::path::PathBuf;

use clap::Args;

use wire::ipc::{self, ConfigError};
use wire::service::Namespace;

use crate::StartupError;

/// `--robot`, `--ns`, `--iceoryx2-config`, `--iceoryx2-prefix`.
///
/// The help texts are the tools' (the options are global there: accepted
/// after a subcommand's own subcommand too); [`crate::CommonArgs`] gives
/// them the processes' texts.
#[derive(Debug, Clone, PartialEq, Eq, Args)]
pub struct TargetArgs {
    /// The robot: a built-in name (gen3, panda) or a robot package folder.
    #[arg(long, default_value = robots::DEFAULT_ROBOT, value_name = "NAME|DIR", global = true)]
    pub robot: String,
    /// Namespace of the robot's services, `pliant/<NS>/...`; default: the
    /// robot package's name.
    #[arg(long, value_name = "NAME", global = true)]
    pub ns: Option<String>,
    /// iceoryx2 config file; iceoryx2's built-in defaults when omitted.
    #[arg(long, value_name = "FILE", global = true)]
    pub iceoryx2_config: Option<PathBuf>,
    /// iceoryx2 file prefix of the system (as given to `pliant up`).
    #[arg(long, value_name = "PREFIX", env = "PLIANT_IOX2_PREFIX", global = true)]
    pub iceoryx2_prefix: Option<String>,
}

/// The processes' help texts of the options that differ from the tools'
/// (argument id, text); the namespace's is the same for both.
pub(crate) const PROCESS_HELP: [(&str, &str); 3] = [
    (
        "robot",
        "The robot: a built-in name (gen3, panda) or a robot package folder (robot.toml and its URDF; `pliant robot init URDF --out DIR` writes one)",
    ),
    (
        "iceoryx2_config",
        "iceoryx2 config file; iceoryx2's built-in defaults when omitted (never `$PWD/config/iceoryx2.toml`)",
    ),
    (
        "iceoryx2_prefix",
        "iceoryx2 file prefix: processes with another prefix are invisible (tests give each run its own)",
    ),
];

impl TargetArgs {
    /// The built-in robot or package folder `robot` in namespace `ns` (the
    /// package's name when `None`), iceoryx2's defaults.
    pub fn new(robot: &str, ns: Option<&str>) -> Self {
        Self {
            robot: robot.to_string(),
            ns: ns.map(str::to_string),
            iceoryx2_config: None,
            iceoryx2_prefix: None,
        }
    }

    /// The robot package `--robot` names.
    pub fn package(&self) -> Result<robots::Package, robots::PackageError> {
        robots::Package::resolve(&self.robot)
    }

    /// The validated namespace: `--ns`, else the package's name.
    pub fn namespace(&self) -> Result<Namespace, StartupError> {
        match &self.ns {
            Some(ns) => Ok(Namespace::new(ns)?),
            None => Ok(Namespace::new(self.package()?.name())?),
        }
    }

    /// The iceoryx2 config these options name (file, then prefix).
    pub fn iceoryx2(&self) -> Result<wire::iceoryx2::config::Config, ConfigError> {
        let mut cfg = ipc::config(self.iceoryx2_config.as_deref())?;
        if let Some(p) = &self.iceoryx2_prefix {
            ipc::set_prefix(&mut cfg, p)?;
        }
        Ok(cfg)
    }

    /// Arguments that hand the same robot and namespace to a child process
    /// (a package folder as its absolute path, the namespace resolved).
    pub fn to_args(&self) -> Vec<String> {
        let robot = self
            .package()
            .map(|p| p.arg())
            .unwrap_or_else(|_| self.robot.clone());
        let mut v = vec!["--robot".to_string(), robot];
        if let Ok(ns) = self.namespace() {
            v.push("--ns".into());
            v.push(ns.as_str().to_string());
        }
        if let Some(c) = &self.iceoryx2_config {
            v.push("--iceoryx2-config".into());
            v.push(c.display().to_string());
        }
        if let Some(p) = &self.iceoryx2_prefix {
            v.push("--iceoryx2-prefix".into());
            v.push(p.clone());
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::{CommandFactory, Parser};

    #[derive(Parser)]
    struct Process {
        #[command(flatten)]
        common: crate::CommonArgs,
    }

    #[derive(Parser)]
    struct Tool {
        #[command(flatten)]
        target: TargetArgs,
    }

    fn arg(cmd: &clap::Command, id: &str) -> (String, bool) {
        let a = cmd
            .get_arguments()
            .find(|a| a.get_id() == id)
            .unwrap_or_else(|| panic!("no argument {id}"));
        (
            a.get_help().map(|h| h.to_string()).unwrap_or_default(),
            a.is_global_set(),
        )
    }

    #[test]
    fn processes_and_tools_share_the_options_with_their_own_help() {
        let process = Process::command();
        process.clone().debug_assert();
        let tool = Tool::command();
        tool.clone().debug_assert();
        for (id, text) in PROCESS_HELP {
            let (p, p_global) = arg(&process, id);
            let (t, t_global) = arg(&tool, id);
            assert_eq!(p, text, "{id}");
            assert_ne!(p, t, "{id}: the tools keep their own text");
            assert!(t_global && !p_global, "{id}: global for the tools only");
        }
        assert_eq!(arg(&process, "ns").0, arg(&tool, "ns").0);
        let p = Process::try_parse_from(["p", "--ns", "x", "--robot", "panda"]).unwrap();
        assert_eq!(p.common.target.robot, "panda");
        assert_eq!(p.common.target.ns.as_deref(), Some("x"));
    }
}
