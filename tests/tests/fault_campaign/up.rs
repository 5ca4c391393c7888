//! A campaign's system: `pliant up --restart` watched by an observer.

use super::*;

/// A `pliant up --restart` in its own namespace, watched by an [`Observer`].
pub(super) struct Up {
    pub(super) ns: TestNamespace,
    pub(super) dir: tempfile::TempDir,
    pub(super) up: ChildGuard,
    pub(super) client: system::Client,
    pub(super) obs: Observer,
}

impl Up {
    pub(super) fn start(tag: &str, timing: &str) -> Up {
        let ns = TestNamespace::new(tag);
        let dir = tempfile::tempdir().unwrap();
        let client = tests::target(&ns).connect("test").expect("test node");
        let obs = Observer::new(&client, timing == "--lockstep");
        let a = args(&[
            "up",
            timing,
            "--restart",
            "-q",
            "--ns",
            &ns.ns,
            "--iceoryx2-prefix",
            &ns.prefix,
        ]);
        let up = ChildGuard::spawn("pliant-up", &bin("pliant"), &a, dir.path());
        let mut u = Up {
            ns,
            dir,
            up,
            client,
            obs,
        };
        u.wait("the system runs", |o| o.cmds.len() > 200);
        // `pliant up` has started all three (its PID lines): a process that
        // dies earlier, within the start-up settle time, stops `pliant up`
        // even with --restart.
        let end = Instant::now() + WATCHDOG;
        while !u.log().contains("pliant up: robot") {
            u.pump();
            assert!(Instant::now() < end, "no PID lines:\n{}", u.log());
            std::thread::sleep(Duration::from_millis(5));
        }
        u
    }

    pub(super) fn log(&self) -> String {
        self.up.stderr_text()
    }

    pub(super) fn pump(&mut self) {
        if let Some(s) = self.up.try_wait() {
            panic!("pliant up exited ({s}):\n{}", self.log());
        }
        self.obs.pump();
    }

    /// Pumps until `done`; panics after the watchdog with the log.
    pub(super) fn wait(&mut self, what: &str, mut done: impl FnMut(&Observer) -> bool) {
        let end = Instant::now() + WATCHDOG;
        loop {
            self.pump();
            if done(&self.obs) {
                return;
            }
            assert!(
                Instant::now() < end,
                "timed out waiting for: {what}\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_micros(300));
        }
    }

    /// Pumps until `n` more plant steps were seen.
    pub(super) fn steps(&mut self, n: usize) {
        let target = self.obs.steps.len() + n;
        self.wait("plant steps", |o| o.steps.len() >= target);
    }

    /// PIDs of `pliant up`'s live children called `name`.
    pub(super) fn pids(&self, name: &str) -> Vec<u32> {
        child_processes(self.up.pid())
            .into_iter()
            .filter(|(_, c)| c == name)
            .map(|(p, _)| p)
            .collect()
    }

    pub(super) fn pid(&self, name: &str) -> u32 {
        let p = self.pids(name);
        assert_eq!(p.len(), 1, "{name} processes {p:?}\n{}", self.log());
        p[0]
    }

    /// Waits until `name` runs under a PID other than `old`.
    pub(super) fn wait_replaced(&mut self, name: &str, old: u32) -> u32 {
        let end = Instant::now() + WATCHDOG;
        loop {
            self.pump();
            let p = self.pids(name);
            if p.len() == 1 && p[0] != old {
                return p[0];
            }
            assert!(
                Instant::now() < end,
                "{name} (pid {old}) not restarted\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Waits until the controller has commanded [`RECOVERED_COMMANDS`]
    /// times since `cmds[from]` and `ok` holds for the latest command; then
    /// the controller's status flows again.
    pub(super) fn wait_recovered(
        &mut self,
        from: usize,
        what: &str,
        ok: impl Fn(&Observer, &Cmd) -> bool,
    ) {
        self.wait(what, |o| {
            o.cmds.len() > from + RECOVERED_COMMANDS
                && ok(o, o.cmds.last().unwrap())
                && o.last_truth
                    .is_some_and(|t| t.flags & Readings::BRAKES_ENGAGED == 0)
        });
    }

    pub(super) fn signal(&self, pid: u32, sig: i32) {
        // SAFETY: kill(2) on a process our child `pliant up` started.
        unsafe { libc::kill(pid as libc::pid_t, sig) };
    }

    /// [`Up::stop`], except that the files of a HAL killed after it had
    /// handed the arm over may remain (nobody opened a node after its
    /// death, so nobody removed them): checks that they are only nodes'
    /// files, starts a node as the next process of the namespace would
    /// (iceoryx2 removes dead nodes then), and removes what even that
    /// leaves (a node killed while being created or removed), saying so.
    pub(super) fn stop_then_next_start(self) {
        let ns = self.stop_processes();
        let files: Vec<_> = ns
            .leftovers()
            .into_iter()
            .filter(|f| !f.to_string_lossy().ends_with(".global_mgmt"))
            .collect();
        if !files.is_empty() {
            assert!(
                files.iter().all(|f| dead_port_leftover(f)),
                "not only dead nodes' files left: {files:?}"
            );
            println!(
                "{} files of killed HALs' nodes left after `pliant up` stopped",
                files.len()
            );
            let next = tests::target(&ns).connect("next-start").unwrap();
            drop(next);
            // Left even so: a HAL killed while iceoryx2 created or removed
            // its node (killed right after its start, or while exiting
            // after the release) leaves a node without its details file,
            // which iceoryx2's dead-node clean-up does not find; one killed
            // while dropping a listener leaves that listener's event file
            // (see `dead_port_leftover`). Reported; removed here so that the
            // test leaves nothing.
            let stuck: Vec<_> = ns
                .leftovers()
                .into_iter()
                .filter(|f| !f.to_string_lossy().ends_with(".global_mgmt"))
                .collect();
            if !stuck.is_empty() {
                println!(
                    "FINDING: {} files of half-created or half-removed nodes stay after the next start: {stuck:?}",
                    stuck.len()
                );
                for f in &stuck {
                    assert!(dead_port_leftover(f), "not a node's file: {}", f.display());
                    let _ = std::fs::remove_file(f);
                }
            }
        }
        assert_clean(&ns);
    }

    /// Stops `pliant up` (SIGINT), checks it exits 0 and leaves nothing.
    pub(super) fn stop(self) {
        let ns = self.stop_processes();
        assert_clean(&ns);
    }

    /// Checks the invariants a last time, stops `pliant up` (SIGINT),
    /// checks it exits 0, drops the test's ports.
    pub(super) fn stop_processes(mut self) -> TestNamespace {
        self.pump();
        // The commands of the last steps taken.
        std::thread::sleep(Duration::from_millis(20));
        while let Ok(Some(c)) = self.obs.currents.take_next() {
            self.obs.on_currents(&c);
        }
        let context = self.log();
        self.obs.assert_invariants(&context);
        self.up.signal(libc::SIGINT);
        let s = self.up.wait_timeout(WATCHDOG).expect("pliant up stops");
        assert!(s.success(), "{s}: {}", self.log());
        let Up {
            ns, client, obs, ..
        } = self;
        drop(obs);
        drop(client);
        ns
    }
}
