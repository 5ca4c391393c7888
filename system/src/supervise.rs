//! Start Pliant's processes as separate OS processes, watch them, and stop
//! them all: on request (Ctrl-C) or as soon as one of them dies.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// One process of the plan: a name for messages, a program and its arguments.
#[derive(Debug, Clone)]
pub struct ProcessSpec {
    /// Short name used in messages (`sim-plant`, `hal`, `controller`).
    pub name: String,
    /// The program to run.
    pub program: PathBuf,
    /// Its arguments.
    pub args: Vec<String>,
}

/// How a supervised run ended.
#[derive(Debug)]
pub enum Outcome {
    /// Stopped on request (Ctrl-C / SIGTERM to `pliant`); all children stopped.
    Requested,
    /// A child exited on its own; the others were stopped.
    Died {
        /// Which process.
        name: String,
        /// Its exit status.
        status: ExitStatus,
    },
}

/// Running children, stopped (SIGTERM, then SIGKILL after a grace period) when
/// dropped, so that a failing caller never leaves processes behind.
pub struct Supervisor {
    children: Vec<(String, Child)>,
    /// Children replaced by a hot swap and asked to exit: their exit is
    /// expected, never a crash; reaped by [`Supervisor::poll`].
    retiring: Vec<(String, Child)>,
    specs: Vec<ProcessSpec>,
    grace: Duration,
    /// Processes restarted so far (with `restart`).
    pub restarts: u32,
    /// File every child's stdout and stderr are appended to (None: inherited).
    log: Option<PathBuf>,
}

/// Install handlers so that SIGINT and SIGTERM set the returned flag instead
/// of killing `pliant` before it has stopped its children.
pub fn stop_flag() -> anyhow::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&flag))?;
    }
    Ok(flag)
}

impl Supervisor {
    /// Start every process of `plan` in order, `settle` apart (so each can
    /// create its services before the next opens them).
    pub fn start(
        plan: &[ProcessSpec],
        settle: Duration,
        quiet: bool,
    ) -> anyhow::Result<Supervisor> {
        Self::start_logged(plan, settle, quiet, None)
    }

    /// [`Supervisor::start`], every child's stdout and stderr appended to
    /// `log` when given (restarts and replacements too): several systems
    /// run side by side (`pliant sim batch`) keep their output apart.
    pub fn start_logged(
        plan: &[ProcessSpec],
        settle: Duration,
        quiet: bool,
        log: Option<&Path>,
    ) -> anyhow::Result<Supervisor> {
        let mut s = Supervisor {
            children: Vec::new(),
            retiring: Vec::new(),
            specs: Vec::new(),
            grace: Duration::from_secs(3),
            restarts: 0,
            log: log.map(Path::to_path_buf),
        };
        for p in plan {
            s.add(p, settle, quiet)?;
        }
        Ok(s)
    }

    /// Start one more process (after those already running), wait `settle`,
    /// and fail if it exited meanwhile: for plans whose later arguments
    /// depend on an earlier process (the emulator's ports).
    pub fn add(&mut self, p: &ProcessSpec, settle: Duration, quiet: bool) -> anyhow::Result<()> {
        let child = spawn(p, quiet, self.log.as_deref())?;
        self.children.push((p.name.clone(), child));
        self.specs.push(p.clone());
        std::thread::sleep(settle);
        if let Some(Outcome::Died { name, status }) = self.poll()? {
            anyhow::bail!("{name} exited right after start ({status})");
        }
        Ok(())
    }

    /// [`Supervisor::add`], but placed before the child `before` (so that
    /// [`Supervisor::stop_all`], which signals in reverse order, stops it
    /// after that one); at the end if there is no such child.
    pub fn add_before(
        &mut self,
        before: &str,
        p: &ProcessSpec,
        settle: Duration,
        quiet: bool,
    ) -> anyhow::Result<()> {
        let child = spawn(p, quiet, self.log.as_deref())?;
        let at = self
            .children
            .iter()
            .position(|(n, _)| n == before)
            .unwrap_or(self.children.len());
        self.children.insert(at, (p.name.clone(), child));
        self.specs.push(p.clone());
        std::thread::sleep(settle);
        if let Some(Outcome::Died { name, status }) = self.poll()? {
            anyhow::bail!("{name} exited right after start ({status})");
        }
        Ok(())
    }

    /// PIDs of the children, by name.
    pub fn pids(&self) -> Vec<(String, u32)> {
        self.children
            .iter()
            .map(|(n, c)| (n.clone(), c.id()))
            .collect()
    }

    /// Whether a child has exited; `Some(Died)` for the first that has.
    /// Retiring children (replaced by [`Supervisor::hand_over`]) that exited
    /// are reaped and reported on stderr, never as `Died`.
    pub fn poll(&mut self) -> anyhow::Result<Option<Outcome>> {
        let mut i = 0;
        while i < self.retiring.len() {
            if let Some(status) = self.retiring[i].1.try_wait()? {
                let (name, child) = self.retiring.remove(i);
                wire::log_line!(
                    "pliant: old {name} (pid {}) exited after the handover ({status})",
                    child.id()
                );
            } else {
                i += 1;
            }
        }
        for (name, child) in &mut self.children {
            if let Some(status) = child.try_wait()? {
                return Ok(Some(Outcome::Died {
                    name: name.clone(),
                    status,
                }));
            }
        }
        Ok(None)
    }

    /// Wait until `stop` is set or a child dies, then stop all children.
    /// With `restart`, a child that dies is started again (same arguments)
    /// and the others keep running.
    pub fn run_until(
        &mut self,
        stop: &AtomicBool,
        restart: bool,
        mut tick: impl FnMut(&mut Supervisor),
    ) -> anyhow::Result<Outcome> {
        loop {
            if stop.load(Ordering::Relaxed) {
                self.stop_all();
                return Ok(Outcome::Requested);
            }
            if let Some(Outcome::Died { name, status }) = self.poll()? {
                if restart {
                    let spec = self
                        .specs
                        .iter()
                        .find(|p| p.name == name)
                        .cloned()
                        .expect("every child has a spec");
                    wire::log_line!("pliant: {name} exited ({status}); restarting it");
                    let child = spawn(&spec, false, self.log.as_deref())?;
                    if let Some(slot) = self.children.iter_mut().find(|(n, _)| *n == name) {
                        slot.1 = child;
                    }
                    self.restarts += 1;
                    continue;
                }
                self.stop_all();
                return Ok(Outcome::Died { name, status });
            }
            tick(self);
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Stop the child called `name` and start `spec` in its place (the
    /// others keep running); later restarts use `spec`.
    pub fn replace(&mut self, name: &str, spec: &ProcessSpec) -> anyhow::Result<()> {
        let Some(pos) = self.children.iter().position(|(n, _)| n == name) else {
            anyhow::bail!("no process '{name}' to replace");
        };
        let (_, mut old) = self.children.remove(pos);
        stop_child(&mut old, self.grace);
        let child = spawn(spec, true, self.log.as_deref())?;
        self.children.insert(pos, (name.to_string(), child));
        if let Some(s) = self.specs.iter_mut().find(|p| p.name == name) {
            *s = spec.clone();
        }
        Ok(())
    }

    /// Hot swap: start `spec` as the new child `name` while the old one keeps
    /// running; the old child is moved to the retiring list (its exit is
    /// expected, the caller asks it to release), and later restarts of
    /// `name` use `spec`. Returns the new child's PID.
    pub fn hand_over(&mut self, name: &str, spec: &ProcessSpec) -> anyhow::Result<u32> {
        let Some(pos) = self.children.iter().position(|(n, _)| n == name) else {
            anyhow::bail!("no process '{name}' to hand over from");
        };
        let child = spawn(spec, false, self.log.as_deref())?;
        let pid = child.id();
        let old = std::mem::replace(&mut self.children[pos].1, child);
        self.retiring.push((name.to_string(), old));
        if let Some(s) = self.specs.iter_mut().find(|p| p.name == name) {
            *s = spec.clone();
        }
        Ok(pid)
    }

    /// The spec `name` was last started with.
    pub fn spec(&self, name: &str) -> Option<&ProcessSpec> {
        self.specs.iter().find(|p| p.name == name)
    }

    /// Retiring children still running (replaced, not yet exited).
    pub fn retiring(&self) -> usize {
        self.retiring.len()
    }

    /// Stop every retiring child (SIGTERM, then SIGKILL after the grace
    /// period): for a handover whose old process ignored the release.
    pub fn stop_retiring(&mut self) {
        for (_, mut child) in self.retiring.drain(..) {
            stop_child(&mut child, self.grace);
        }
    }

    /// SIGTERM every child, wait up to the grace period, then SIGKILL.
    /// Children are always reaped, so iceoryx2 sees them as gone.
    pub fn stop_all(&mut self) {
        // Reverse start order: the controller first, so that it stops
        // commanding before the HAL and the plant go away.
        self.stop_retiring();
        for (_, child) in self.children.iter_mut().rev() {
            if child.try_wait().ok().flatten().is_none() {
                // SAFETY: kill(2) with a PID we own and a valid signal number.
                unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
            }
        }
        let deadline = Instant::now() + self.grace;
        for (_, child) in self.children.iter_mut() {
            while child.try_wait().ok().flatten().is_none() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(10));
            }
            if child.try_wait().ok().flatten().is_none() {
                let _ = child.kill();
            }
            let _ = child.wait();
        }
        self.children.clear();
    }
}

fn stop_child(child: &mut Child, grace: Duration) {
    if child.try_wait().ok().flatten().is_none() {
        // SAFETY: kill(2) with a PID we own and a valid signal number.
        unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    }
    let deadline = Instant::now() + grace;
    while child.try_wait().ok().flatten().is_none() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(10));
    }
    if child.try_wait().ok().flatten().is_none() {
        let _ = child.kill();
    }
    let _ = child.wait();
}

fn spawn(p: &ProcessSpec, quiet: bool, log: Option<&Path>) -> anyhow::Result<Child> {
    let mut cmd = Command::new(&p.program);
    cmd.args(&p.args).stdin(Stdio::null());
    if quiet {
        cmd.stdout(Stdio::null());
    }
    if let Some(path) = log {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| anyhow::anyhow!("cannot open the log {}: {e}", path.display()))?;
        if !quiet {
            cmd.stdout(file.try_clone()?);
        }
        cmd.stderr(file);
    }
    cmd.spawn()
        .map_err(|e| anyhow::anyhow!("cannot start {} ({}): {e}", p.name, p.program.display()))
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        self.stop_all();
    }
}
