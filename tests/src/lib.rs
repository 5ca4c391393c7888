//! Shared helpers for the end-to-end tests in `tests/tests/`: a running
//! three-process system as a [`system::Session`] of guarded children
//! ([`start`], [`TestProcesses`]) and `pliant swap-hal` drivers, built on
//! the workspace's harness (`test-support`: binaries, guarded children, one
//! namespace and prefix per test, leftover check), re-exported here.

#![forbid(unsafe_code)]

pub mod readme;

use std::time::{Duration, Instant};

use anyhow::bail;
use system::plan::plan_in;
use system::{
    HalChoice, Processes, Session, SessionOptions, SystemOptions, TargetArgs, TimingMode,
};

pub use test_support::{
    ChildGuard, TestNamespace, args, bin, bin_dir, exclusive, run_command_with_timeout,
    run_with_timeout, shared, wait_for, wait_until,
};

/// Joints of the built-in Gen3 every [`start`]ed system runs.
pub const N: usize = 7;

/// Watchdog of a test system's start ([`Session::wait_running`]).
pub const STARTUP: Duration = Duration::from_secs(60);

/// How long a test waits for the controller's answer to a setpoint.
pub const ANSWER: Duration = Duration::from_secs(20);

/// A test's running system: the session over its guarded children.
pub type TestSession = Session<TestProcesses>;

/// The processes of a test's system: guarded children (their output in
/// files of `dir`), and the test's namespace, which drops after them.
pub struct TestProcesses {
    /// The children, in start order.
    pub children: Vec<ChildGuard>,
    /// Scratch directory (the children's output, CSV logs).
    pub dir: tempfile::TempDir,
    /// Namespace; the last field, so it drops after the children (its
    /// prefix is given back then).
    pub ns: TestNamespace,
}

impl TestProcesses {
    /// The child called `name`.
    pub fn child(&mut self, name: &str) -> &mut ChildGuard {
        self.children
            .iter_mut()
            .find(|c| c.name == name)
            .expect("child")
    }

    /// Takes the child called `name` out of the system (it is no longer
    /// checked, nor stopped with the others).
    pub fn take(&mut self, name: &str) -> ChildGuard {
        let pos = self
            .children
            .iter()
            .position(|c| c.name == name)
            .expect("child");
        self.children.remove(pos)
    }

    /// Stop all children (controller first), check they exited 0, and
    /// check that no file with the namespace's prefix is left but
    /// iceoryx2's global management segment (which outlives every node by
    /// design; then removed). Call on [`Session::into_processes`], so the
    /// session's ports are closed first.
    pub fn stop_and_check_clean(mut self) {
        for c in self.children.iter_mut().rev() {
            let s = c.stop().expect("status");
            assert!(
                s.success(),
                "{} stopped with {s}:\n{}",
                c.name,
                c.stderr_text()
            );
        }
        assert_clean(&self.ns);
    }
}

impl Processes for TestProcesses {
    fn check(&mut self) -> anyhow::Result<()> {
        for c in &mut self.children {
            if let Some(s) = c.try_wait() {
                bail!("{} exited early ({s}):\n{}", c.name, c.stderr_text());
            }
        }
        Ok(())
    }

    fn stop_all(&mut self) {
        for c in self.children.iter_mut().rev() {
            c.stop();
        }
    }

    fn describe(&self) -> String {
        self.children
            .iter()
            .map(|c| format!("{} stderr:\n{}", c.name, c.stderr_text()))
            .collect::<Vec<_>>()
            .join("\n")
    }
}

/// The target arguments of `ns`: the built-in Gen3 in the test's
/// namespace and iceoryx2 prefix.
pub fn target(ns: &TestNamespace) -> TargetArgs {
    TargetArgs {
        robot: robots::DEFAULT_ROBOT.into(),
        ns: Some(ns.ns.clone()),
        iceoryx2_config: None,
        iceoryx2_prefix: Some(ns.prefix.clone()),
    }
}

/// Common arguments of the three processes in `ns` with timing `timing`
/// (for a process a test starts itself).
pub fn common(ns: &TestNamespace, timing: &str) -> Vec<String> {
    args(&[
        "--ns",
        &ns.ns,
        "--iceoryx2-prefix",
        &ns.prefix,
        "--timing",
        timing,
    ])
}

/// Extra arguments per process for [`start`].
#[derive(Debug, Default, Clone)]
pub struct Extra {
    /// For sim-plant.
    pub plant: Vec<String>,
    /// For hal.
    pub hal: Vec<String>,
    /// For controller.
    pub controller: Vec<String>,
}

impl Extra {
    /// Per process, as the plan takes them, with the HAL's patience in
    /// lockstep unless the test set it.
    fn per_process(&self, timing: TimingMode) -> Vec<(String, Vec<String>)> {
        let mut hal = Vec::new();
        // Lockstep results must not depend on the machine's load: with the
        // default 100 ms answer timeout a controller descheduled that long
        // (two test binaries on 2 CPUs) made the HAL hold commands, and a
        // test saw it as a control error. Likewise the device: a plant
        // descheduled for the default 100 ms made the HAL count it lost
        // (exit 3) mid-test.
        for flag in ["--lockstep-timeout", "--device-timeout"] {
            if timing == TimingMode::Lockstep && !self.hal.iter().any(|m| m == flag) {
                hal.extend(args(&[flag, "10000"]));
            }
        }
        hal.extend(self.hal.iter().cloned());
        vec![
            ("sim-plant".into(), self.plant.clone()),
            ("hal".into(), hal),
            ("controller".into(), self.controller.clone()),
        ]
    }
}

/// Start plant, HAL, controller (lockstep) with `extra` arguments.
pub fn start(tag: &str, extra: &Extra) -> TestSession {
    start_timed(tag, "lockstep", extra)
}

/// Start the three with timing `timing` (`lockstep` or `realtime`), as
/// `pliant up` plans them, each a guarded child of the test; the session's
/// ports are open before the first starts.
pub fn start_timed(tag: &str, timing: &str, extra: &Extra) -> TestSession {
    start_configured(tag, timing, extra, None)
}

/// [`start_timed`] with a system file (`pliant up --config`), given as
/// its text: written into the session's folder as `system.toml`.
pub fn start_configured(
    tag: &str,
    timing: &str,
    extra: &Extra,
    config: Option<&str>,
) -> TestSession {
    let ns = TestNamespace::new(tag);
    let dir = tempfile::tempdir().unwrap();
    let timing = match timing {
        "lockstep" => TimingMode::Lockstep,
        "realtime" => TimingMode::Realtime,
        other => panic!("timing {other:?}: accepted lockstep or realtime"),
    };
    let config = config.map(|text| {
        let path = dir.path().join("system.toml");
        std::fs::write(&path, text).unwrap();
        path
    });
    let opts = SystemOptions {
        robot: target(&ns),
        timing,
        config,
        law: None,
        pin: None,
        fifo: None,
        mlock: false,
        extra: extra.per_process(timing),
        controller_cmd: None,
    };
    let specs = plan_in(&opts, HalChoice::Sim, dir.path(), &bin_dir()).expect("the plan");
    Session::launch(
        &opts.robot,
        "test",
        specs,
        N,
        &SessionOptions::default(),
        |specs| {
            let children = specs
                .iter()
                .map(|p| ChildGuard::spawn(&p.name, &p.program, &p.args, dir.path()))
                .collect();
            Ok(TestProcesses { children, dir, ns })
        },
    )
    .expect("the session")
}

/// Only iceoryx2's global management segment may remain under `ns.prefix`;
/// it is removed and the tree re-checked empty.
pub fn assert_clean(ns: &TestNamespace) {
    ns.assert_clean();
}

/// `value` of the word `key=value` in `line`; panics naming the key.
pub fn field<'a>(line: &'a str, key: &str) -> &'a str {
    line.split_whitespace()
        .find_map(|w| w.strip_prefix(key).and_then(|r| r.strip_prefix('=')))
        .unwrap_or_else(|| panic!("no {key}= in {line:?}"))
}

/// What one `pliant swap-hal` printed on stdout.
#[derive(Debug, Clone)]
pub struct SwapOutput {
    /// All of stdout.
    pub stdout: String,
    /// The report line (`old_hal=… new_hal=… lost_periods=…`).
    pub report: String,
}

impl SwapOutput {
    /// A `key=value` of the report.
    pub fn field(&self, key: &str) -> &str {
        field(&self.report, key)
    }

    /// A HAL instance id of the report (`old_hal` or `new_hal`, hex).
    pub fn hal_id(&self, key: &str) -> u64 {
        u64::from_str_radix(self.field(key).trim_start_matches("0x"), 16)
            .unwrap_or_else(|e| panic!("{key} in {:?}: {e}", self.report))
    }
}

/// Runs `pliant swap-hal ARGS --robot … --iceoryx2-prefix …` for `ns`
/// (90 s at most); panics with its stderr and `context()` (e.g. the
/// supervisor's stderr) unless it succeeds and prints its report line.
pub fn swap_hal(ns: &TestNamespace, a: &[&str], context: impl Fn() -> String) -> SwapOutput {
    let mut argv = args(&["swap-hal"]);
    argv.extend(args(a));
    argv.extend(args(&["--ns", &ns.ns, "--iceoryx2-prefix", &ns.prefix]));
    let out = run_with_timeout(&bin("pliant"), &argv, Duration::from_secs(90));
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "pliant swap-hal {a:?} failed: {}\n{}",
        String::from_utf8_lossy(&out.stderr),
        context()
    );
    let report = stdout
        .lines()
        .find(|l| l.starts_with("old_hal="))
        .unwrap_or_else(|| panic!("no report line in {stdout:?}"))
        .to_string();
    SwapOutput { stdout, report }
}

/// Waits (at most `timeout`) until a supervising `pliant up` has reported
/// `n` handovers and reaped `n` old HALs that exited cleanly.
pub fn wait_handovers(up: &ChildGuard, n: usize, timeout: Duration) {
    let end = Instant::now() + timeout;
    let done = |e: &str| {
        e.matches("HAL handed over").count() == n
            && e.matches("exited after the handover (exit status: 0)")
                .count()
                == n
    };
    while !done(&up.stderr_text()) {
        assert!(
            Instant::now() < end,
            "not {n} clean handovers:\n{}",
            up.stderr_text()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Live child processes of `parent` as (PID, command name from
/// /proc/PID/stat), zombies excluded: how a test finds the processes a
/// `pliant up` started (and restarted) to signal them.
pub fn child_processes(parent: u32) -> Vec<(u32, String)> {
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in rd.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        // `pid (comm) state ppid …`; comm may hold spaces and parentheses.
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else {
            continue;
        };
        let comm = &stat[open + 1..close];
        let mut rest = stat[close + 1..].split_whitespace();
        let state = rest.next();
        let ppid = rest.next().and_then(|p| p.parse::<u32>().ok());
        if ppid == Some(parent) && state != Some("Z") {
            out.push((pid, comm.to_string()));
        }
    }
    out.sort();
    out
}

/// A swap test's view of a running system: the plant's truth, the HAL's
/// sensors and the controller's status, each sample kept.
pub struct SwapWatch {
    truth: wire::ipc::Receiver<wire::Truth>,
    sensors: wire::ipc::Receiver<wire::Sensors>,
    status: wire::ipc::Receiver<wire::Status>,
}

/// What [`SwapWatch::follow`] saw.
#[derive(Debug, Clone, Copy)]
pub struct Followed {
    /// The share of the watched plant periods that a command drove.
    pub commanded: f64,
    /// The largest link motion from the first watched period, rad.
    pub drift: f64,
}

impl SwapWatch {
    /// The three readers on `client`'s system.
    pub fn new(client: &system::Client) -> Self {
        use wire::service::{self, Buffer};
        Self {
            truth: wire::ipc::Receiver::create(
                &client.node,
                &service::truth(&client.ns),
                Buffer::All,
            )
            .expect("truth reader"),
            sensors: wire::ipc::Receiver::create(
                &client.node,
                &service::sensors(&client.ns),
                Buffer::All,
            )
            .expect("sensors reader"),
            status: client.status().expect("status reader"),
        }
    }

    /// The first HAL instance the controller answers after more than 100
    /// commands.
    pub fn first_hal(&self, up: &mut ChildGuard) -> u64 {
        let end = Instant::now() + Duration::from_secs(120);
        loop {
            if let Ok(Some(s)) = self.status.take_next()
                && s.hal_instance_id != 0
                && s.commands > 100
            {
                return s.hal_instance_id;
            }
            assert!(
                up.try_wait().is_none(),
                "pliant up exited:\n{}",
                up.stderr_text()
            );
            assert!(Instant::now() < end, "not running:\n{}", up.stderr_text());
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Waits until the controller answers HAL `id` and a sensors sample of
    /// `id` says `backend`; then watches `periods` plant periods.
    pub fn follow(
        &self,
        up: &mut ChildGuard,
        id: u64,
        backend: wire::BackendKind,
        periods: usize,
    ) -> Followed {
        let end = Instant::now() + Duration::from_secs(120);
        let (mut answered, mut seen_backend) = (false, false);
        while !(answered && seen_backend) {
            while let Ok(Some(s)) = self.status.take_next() {
                answered |= s.hal_instance_id == id;
            }
            while let Ok(Some(s)) = self.sensors.take_next() {
                if s.hal_instance_id == id {
                    assert_eq!(s.backend_kind, backend.code(), "HAL {id:#x}");
                    seen_backend = true;
                }
            }
            assert!(
                up.try_wait().is_none(),
                "pliant up exited:\n{}",
                up.stderr_text()
            );
            assert!(
                Instant::now() < end,
                "HAL {id:#x} not followed:\n{}",
                up.stderr_text()
            );
            std::thread::sleep(Duration::from_millis(2));
        }
        while let Ok(Some(_)) = self.truth.take_next() {}
        let (mut seen, mut commanded, mut drift) = (0usize, 0usize, 0.0f64);
        let mut q0: Option<Vec<f64>> = None;
        while seen < periods {
            while let Ok(Some(t)) = self.truth.take_next() {
                seen += 1;
                commanded += usize::from(t.flags & wire::Readings::UNCOMMANDED == 0);
                let q = &t.q[..t.n_joints as usize];
                match &q0 {
                    None => q0 = Some(q.to_vec()),
                    Some(q0) => {
                        for (a, b) in q.iter().zip(q0) {
                            drift = drift.max((a - b).abs());
                        }
                    }
                }
            }
            while let Ok(Some(_)) = self.status.take_next() {}
            while let Ok(Some(_)) = self.sensors.take_next() {}
            assert!(
                up.try_wait().is_none(),
                "pliant up exited:\n{}",
                up.stderr_text()
            );
            assert!(Instant::now() < end, "plant stalled:\n{}", up.stderr_text());
            std::thread::sleep(Duration::from_millis(5));
        }
        Followed {
            commanded: commanded as f64 / seen as f64,
            drift,
        }
    }
}
