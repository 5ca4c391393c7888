//! Shared helpers for the end-to-end tests in `tests/tests/`: locate the real
//! binaries, start them as guarded child processes, give each test its own
//! robot namespace and iceoryx2 prefix, and check what was left in shared
//! memory.

pub mod readme;

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// The directory with the workspace's binaries (`target/<profile>`), found
/// from the test executable (`target/<profile>/deps/<test>`).
/// `CARGO_BIN_EXE_*` covers only a package's own binaries, so it is no help here.
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let deps = exe.parent().expect("deps dir");
    deps.parent().expect("profile dir").to_path_buf()
}

/// Path of binary `name`; panics with the command that builds it if absent.
pub fn bin(name: &str) -> PathBuf {
    let p = bin_dir().join(name);
    assert!(
        p.exists(),
        "binary {} not built; run `cargo test --workspace` (it builds every binary)",
        p.display()
    );
    p
}

static COUNTER: AtomicUsize = AtomicUsize::new(0);

/// A robot namespace and iceoryx2 prefix unique to this test in this run:
/// parallel tests never see each other's services or files. When the last
/// clone drops (a passing or a failing test), the prefix is given back
/// ([`wire::ipc::release_prefix`]: dead nodes' files, then the global
/// segment if no node is alive), so a failed test leaves nothing either.
/// Declare it before the children of the test, so it drops after them.
#[derive(Debug, Clone)]
pub struct Namespace {
    /// Robot name (`pliant/<robot>/...`).
    pub robot: String,
    /// iceoryx2 file prefix.
    pub prefix: String,
    _owned: std::sync::Arc<wire::ipc::PrefixGuard>,
}

impl Namespace {
    /// A fresh namespace tagged with `tag` (the test's name).
    pub fn new(tag: &str) -> Self {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let id = format!("{}_{}", std::process::id(), n);
        let prefix = format!("pt{id}_");
        let mut cfg = wire::ipc::config(None).expect("iceoryx2 default config");
        wire::ipc::set_prefix(&mut cfg, &prefix).expect("valid prefix");
        Namespace {
            robot: format!("t{id}_{tag}"),
            prefix,
            _owned: std::sync::Arc::new(wire::ipc::PrefixGuard::new(&cfg)),
        }
    }

    /// Files in /dev/shm and /tmp/iceoryx2 (recursively) whose name starts with the prefix.
    pub fn leftovers(&self) -> Vec<PathBuf> {
        let mut out = Vec::new();
        collect(Path::new("/dev/shm"), &self.prefix, &mut out);
        collect(Path::new("/tmp/iceoryx2"), &self.prefix, &mut out);
        out
    }
}

fn collect(dir: &Path, prefix: &str, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        if p.is_dir() {
            collect(&p, prefix, out);
        } else if e.file_name().to_string_lossy().starts_with(prefix) {
            out.push(p);
        }
    }
}

/// A child process that is stopped when the guard drops (SIGTERM, then
/// SIGKILL after 3 s) and that the kernel kills if the test process dies
/// first (PR_SET_PDEATHSIG), so a failing or aborted test leaves nothing behind.
pub struct ChildGuard {
    /// Name for messages.
    pub name: String,
    child: Option<Child>,
    /// File with the child's stdout.
    pub stdout: PathBuf,
    /// File with the child's stderr.
    pub stderr: PathBuf,
}

impl ChildGuard {
    /// Start `program` with `args`, output to files in `dir`.
    pub fn spawn(name: &str, program: &Path, args: &[String], dir: &Path) -> ChildGuard {
        Self::spawn_env(name, program, args, dir, &[])
    }

    /// As [`ChildGuard::spawn`], with `env` set (name, value) on top of the
    /// test's own environment.
    pub fn spawn_env(
        name: &str,
        program: &Path,
        args: &[String],
        dir: &Path,
        env: &[(&str, std::ffi::OsString)],
    ) -> ChildGuard {
        let stdout = dir.join(format!("{name}.out"));
        let stderr = dir.join(format!("{name}.err"));
        let mut cmd = Command::new(program);
        cmd.args(args)
            .envs(env.iter().map(|(k, v)| (k, v)))
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&stdout).unwrap())
            .stderr(std::fs::File::create(&stderr).unwrap())
            .current_dir(dir);
        // SAFETY: prctl is async-signal-safe; called between fork and exec.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
                Ok(())
            });
        }
        let child = cmd
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {}: {e}", program.display()));
        ChildGuard {
            name: name.to_string(),
            child: Some(child),
            stdout,
            stderr,
        }
    }

    /// PID of the child.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map(|c| c.id()).unwrap_or(0)
    }

    /// Exit status if it has exited.
    pub fn try_wait(&mut self) -> Option<ExitStatus> {
        self.child
            .as_mut()
            .and_then(|c| c.try_wait().ok().flatten())
    }

    /// Wait for exit up to `timeout`; `None` if it is still running.
    pub fn wait_timeout(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let end = Instant::now() + timeout;
        loop {
            if let Some(s) = self.try_wait() {
                return Some(s);
            }
            if Instant::now() > end {
                return None;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Send `sig` to the child.
    pub fn signal(&self, sig: i32) {
        if let Some(c) = &self.child {
            // SAFETY: kill(2) on our own child's PID.
            unsafe { libc::kill(c.id() as libc::pid_t, sig) };
        }
    }

    /// Stop (SIGTERM, grace 3 s, then SIGKILL) and reap; returns the status.
    pub fn stop(&mut self) -> Option<ExitStatus> {
        let mut child = self.child.take()?;
        if let Ok(Some(s)) = child.try_wait() {
            return Some(s);
        }
        // SAFETY: kill(2) on our own child's PID.
        unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
        let end = Instant::now() + Duration::from_secs(3);
        while Instant::now() < end {
            if let Ok(Some(s)) = child.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = child.kill();
        child.wait().ok()
    }

    /// The child's stderr so far.
    pub fn stderr_text(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// The child's stdout so far.
    pub fn stdout_text(&self) -> String {
        std::fs::read_to_string(&self.stdout).unwrap_or_default()
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Run `program args` to completion with a watchdog: killed after `timeout`
/// (the test then fails on the status), output captured.
pub fn run_with_timeout(program: &Path, args: &[String], timeout: Duration) -> Output {
    let dir = tempfile::tempdir().unwrap();
    let mut g = ChildGuard::spawn("run", program, args, dir.path());
    let status = match g.wait_timeout(timeout) {
        Some(s) => s,
        None => {
            let _ = g.stop();
            panic!(
                "{} {:?} did not finish within {:?}\nstderr:\n{}",
                program.display(),
                args,
                timeout,
                g.stderr_text()
            );
        }
    };
    let out = Output {
        status,
        stdout: std::fs::read(&g.stdout).unwrap_or_default(),
        stderr: std::fs::read(&g.stderr).unwrap_or_default(),
    };
    g.child = None;
    out
}

/// A running three-process system in its own namespace, plus the test's own
/// node to watch and command it. Everything is stopped on drop.
pub struct System {
    /// Scratch directory (logs of the children, CSV logs).
    pub dir: tempfile::TempDir,
    /// The children, in start order.
    pub children: Vec<ChildGuard>,
    /// The test's client (node in the same namespace).
    pub client: tools::client::Client,
    /// Truth samples (every one).
    pub truth: wire::ipc::Receiver<wire::Truth>,
    /// Status samples (every one).
    pub status: wire::ipc::Receiver<wire::Status>,
    /// Latest truth seen.
    pub last_truth: Option<wire::Truth>,
    /// Latest status seen.
    pub last_status: Option<wire::Status>,
    /// Namespace; the last field, so it drops after the children and the
    /// client (its prefix is given back then).
    pub ns: Namespace,
}

/// Extra arguments per process for [`System::start`].
#[derive(Debug, Default, Clone)]
pub struct Extra {
    /// For sim-plant.
    pub plant: Vec<String>,
    /// For hal.
    pub hal: Vec<String>,
    /// For controller.
    pub controller: Vec<String>,
}

/// Turn `&str` arguments into owned ones.
pub fn args(a: &[&str]) -> Vec<String> {
    a.iter().map(|s| s.to_string()).collect()
}

impl System {
    /// The RobotArgs of this namespace.
    pub fn robot_args(ns: &Namespace) -> tools::client::RobotArgs {
        tools::client::RobotArgs {
            robot: ns.robot.clone(),
            iceoryx2_config: None,
            iceoryx2_prefix: Some(ns.prefix.clone()),
        }
    }

    /// Common arguments of the three processes in `ns`, lockstep.
    pub fn common(ns: &Namespace, timing: &str) -> Vec<String> {
        args(&[
            "--robot",
            &ns.robot,
            "--iceoryx2-prefix",
            &ns.prefix,
            "--timing",
            timing,
        ])
    }

    /// Start plant, HAL, controller (lockstep) with `extra` arguments.
    pub fn start(tag: &str, extra: &Extra) -> System {
        Self::start_timed(tag, "lockstep", extra)
    }

    /// Start the three with timing `timing`.
    pub fn start_timed(tag: &str, timing: &str, extra: &Extra) -> System {
        let ns = Namespace::new(tag);
        let dir = tempfile::tempdir().unwrap();
        let client = Self::robot_args(&ns).connect("test").expect("test node");
        let truth = wire::ipc::Receiver::create(
            &client.node,
            &wire::service::truth(&client.robot),
            wire::service::Buffer::All,
        )
        .unwrap();
        let status = wire::ipc::Receiver::create(
            &client.node,
            &wire::service::status(&client.robot),
            wire::service::Buffer::All,
        )
        .unwrap();
        let mut children = Vec::new();
        for (name, more) in [
            ("sim-plant", &extra.plant),
            ("hal", &extra.hal),
            ("controller", &extra.controller),
        ] {
            let mut a = Self::common(&ns, timing);
            // Lockstep results must not depend on the machine's load: with
            // the default 100 ms answer timeout a controller descheduled
            // that long (two test binaries on 2 CPUs) made the HAL hold
            // commands, and a test saw it as a control error.
            if name == "hal"
                && timing == "lockstep"
                && !more.iter().any(|m| m == "--lockstep-timeout")
            {
                a.extend(args(&["--lockstep-timeout", "10000"]));
            }
            a.extend(more.iter().cloned());
            children.push(ChildGuard::spawn(name, &bin(name), &a, dir.path()));
        }
        System {
            ns,
            dir,
            children,
            client,
            truth,
            status,
            last_truth: None,
            last_status: None,
        }
    }

    /// The child called `name`.
    pub fn child(&mut self, name: &str) -> &mut ChildGuard {
        self.children
            .iter_mut()
            .find(|c| c.name == name)
            .expect("child")
    }

    /// Take every pending sample; fail the test if a child died.
    pub fn pump(&mut self) {
        for c in &mut self.children {
            if let Some(s) = c.try_wait() {
                panic!("{} exited early ({s}):\n{}", c.name, c.stderr_text());
            }
        }
        while let Ok(Some(s)) = self.status.take_next() {
            self.last_status = Some(s);
        }
        while let Ok(Some(s)) = self.truth.take_next() {
            self.last_truth = Some(s);
        }
    }

    /// Simulated time of the latest truth sample, s.
    pub fn t(&self) -> f64 {
        self.last_truth
            .map_or(0.0, |s| s.device_time_ns as f64 * 1e-9)
    }

    /// Wait until the controller runs (status and truth seen); watchdog 60 s.
    pub fn wait_running(&mut self) {
        let end = Instant::now() + Duration::from_secs(60);
        while self.last_status.is_none() || self.last_truth.is_none() || self.t() <= 0.0 {
            self.pump();
            assert!(
                Instant::now() < end,
                "system did not start; controller stderr:\n{}",
                self.children[2].stderr_text()
            );
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Run until `dt` s of simulated time have passed, calling `each` on every
    /// truth sample; watchdog 120 s of wall time.
    pub fn advance_with(&mut self, dt: f64, mut each: impl FnMut(&wire::Truth)) {
        let start = self.t();
        let end = Instant::now() + Duration::from_secs(120);
        while self.t() < start + dt {
            for c in &mut self.children {
                if let Some(s) = c.try_wait() {
                    panic!("{} exited early ({s}):\n{}", c.name, c.stderr_text());
                }
            }
            while let Ok(Some(s)) = self.status.take_next() {
                self.last_status = Some(s);
            }
            while let Ok(Some(s)) = self.truth.take_next() {
                each(&s);
                self.last_truth = Some(s);
            }
            assert!(
                Instant::now() < end,
                "the loop stopped advancing at t = {}",
                self.t()
            );
            std::thread::sleep(Duration::from_micros(300));
        }
    }

    /// [`System::advance_with`] without a callback.
    pub fn advance(&mut self, dt: f64) {
        self.advance_with(dt, |_| {});
    }

    /// Latest truth.
    pub fn truth_now(&self) -> wire::Truth {
        self.last_truth.expect("truth seen")
    }

    /// Latest status.
    pub fn status_now(&self) -> wire::Status {
        self.last_status.expect("status seen")
    }

    /// Send a setpoint through the same path `pliant set` uses.
    pub fn set(&self, sp: wire::Setpoint) -> tools::client::SetpointAnswer {
        self.client
            .send_setpoint(sp, Duration::from_secs(20))
            .expect("controller answers")
    }

    /// Stop all children (controller first), check they exited 0, and check
    /// that no file with the namespace's prefix is left but iceoryx2's global
    /// management segment (which outlives every node by design; then removed).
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
        let System {
            ns,
            client,
            truth,
            status,
            ..
        } = self;
        drop(truth);
        drop(status);
        drop(client);
        assert_clean(&ns);
    }
}

/// Only iceoryx2's global management segment may remain under `ns.prefix`;
/// it is removed and the tree re-checked empty.
pub fn assert_clean(ns: &Namespace) {
    let left: Vec<PathBuf> = ns
        .leftovers()
        .into_iter()
        .filter(|p| !p.to_string_lossy().ends_with(".global_mgmt"))
        .collect();
    assert!(left.is_empty(), "iceoryx2 files left behind: {left:?}");
    let mut cfg = wire::ipc::config(None).unwrap();
    wire::ipc::set_prefix(&mut cfg, &ns.prefix).unwrap();
    // Every process of this prefix has stopped: no node is alive.
    wire::ipc::release_prefix(&cfg);
    assert!(
        ns.leftovers().is_empty(),
        "left after removing the global segment: {:?}",
        ns.leftovers()
    );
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
pub fn swap_hal(ns: &Namespace, a: &[&str], context: impl Fn() -> String) -> SwapOutput {
    let mut argv = args(&["swap-hal"]);
    argv.extend(args(a));
    argv.extend(args(&[
        "--robot",
        &ns.robot,
        "--iceoryx2-prefix",
        &ns.prefix,
    ]));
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
