//! Shared helpers for the end-to-end tests in `tests/tests/`: locate the real
//! binaries, start them as guarded child processes, give each test its own
//! robot namespace and iceoryx2 prefix, and check what was left in shared
//! memory.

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
    assert!(p.exists(), "binary {} not built; run `cargo test --workspace` (it builds every binary)", p.display());
    p
}

static COUNTER: AtomicUsize = AtomicUsize::new(0);

/// A robot namespace and iceoryx2 prefix unique to this test in this run:
/// parallel tests never see each other's services or files.
#[derive(Debug, Clone)]
pub struct Namespace {
    /// Robot name (`pliant/<robot>/...`).
    pub robot: String,
    /// iceoryx2 file prefix.
    pub prefix: String,
}

impl Namespace {
    /// A fresh namespace tagged with `tag` (the test's name).
    pub fn new(tag: &str) -> Self {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let id = format!("{}_{}", std::process::id(), n);
        Namespace { robot: format!("t{id}_{tag}"), prefix: format!("pt{id}_") }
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
    let Ok(rd) = std::fs::read_dir(dir) else { return };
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
        let stdout = dir.join(format!("{name}.out"));
        let stderr = dir.join(format!("{name}.err"));
        let mut cmd = Command::new(program);
        cmd.args(args)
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
        let child = cmd.spawn().unwrap_or_else(|e| panic!("cannot start {}: {e}", program.display()));
        ChildGuard { name: name.to_string(), child: Some(child), stdout, stderr }
    }

    /// PID of the child.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map(|c| c.id()).unwrap_or(0)
    }

    /// Exit status if it has exited.
    pub fn try_wait(&mut self) -> Option<ExitStatus> {
        self.child.as_mut().and_then(|c| c.try_wait().ok().flatten())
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
            panic!("{} {:?} did not finish within {:?}\nstderr:\n{}", program.display(), args, timeout, g.stderr_text());
        }
    };
    let out = Output { status, stdout: std::fs::read(&g.stdout).unwrap_or_default(), stderr: std::fs::read(&g.stderr).unwrap_or_default() };
    g.child = None;
    out
}
