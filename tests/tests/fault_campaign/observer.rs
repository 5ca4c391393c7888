//! The observer of a campaign: every truth, status and currents sample,
//! checked as it arrives.

use super::*;

/// Every sample of truth, status and currents, checked as it arrives.
pub(super) struct Observer {
    pub(super) truth: Receiver<Truth>,
    pub(super) status: Receiver<Status>,
    pub(super) currents: Receiver<Currents>,
    pub(super) lockstep: bool,
    pub(super) q_start: Option<[f64; N]>,
    pub(super) last_truth: Option<Truth>,
    pub(super) steps: Vec<Step>,
    /// Device time of the last step of each plant instance, ns.
    pub(super) epoch_end_ns: Vec<u64>,
    pub(super) truth_lost: u64,
    pub(super) max_dev: f64,
    /// Real time: steps flagged UNCOMMANDED with the brakes released.
    pub(super) uncommanded_free: u64,
    pub(super) uncommanded_run: u64,
    pub(super) max_uncommanded_run: u64,
    pub(super) max_uncommanded_qd: f64,
    /// Lockstep: steps flagged UNCOMMANDED (must stay 0).
    pub(super) uncommanded_lockstep: u64,
    // Currents.
    pub(super) cur_epoch: u32,
    pub(super) last_readings_seq: u64,
    pub(super) last_cur: HashMap<u64, u64>,
    pub(super) last_cur_hal: u64,
    pub(super) answered: HashSet<(u32, u64)>,
    pub(super) unverified: HashSet<(u32, u64)>,
    pub(super) currents_lost: u64,
    pub(super) hal_order: Vec<u64>,
    pub(super) hal_alternations: u64,
    pub(super) held_run: u64,
    pub(super) max_held_run: u64,
    /// Safe-state commands (brakes) seen.
    pub(super) brake_commands: u64,
    // Status.
    pub(super) last_status: Option<Status>,
    pub(super) cmds: Vec<Cmd>,
    pub(super) status_epoch: u32,
    pub(super) controller_starts: u64,
}

impl Observer {
    pub(super) fn new(client: &system::Client, lockstep: bool) -> Observer {
        let node = &client.node;
        Observer {
            truth: Receiver::create(node, &service::truth(&client.ns), Buffer::All)
                .expect("truth subscriber"),
            status: Receiver::create(node, &service::status(&client.ns), Buffer::All)
                .expect("status subscriber"),
            currents: Receiver::create(&client.node, &service::currents(&client.ns), Buffer::All)
                .expect("currents subscriber"),
            lockstep,
            q_start: None,
            last_truth: None,
            steps: Vec::new(),
            epoch_end_ns: vec![0],
            truth_lost: 0,
            max_dev: 0.0,
            uncommanded_free: 0,
            uncommanded_run: 0,
            max_uncommanded_run: 0,
            max_uncommanded_qd: 0.0,
            uncommanded_lockstep: 0,
            cur_epoch: 0,
            last_readings_seq: 0,
            last_cur: HashMap::new(),
            last_cur_hal: 0,
            answered: HashSet::new(),
            unverified: HashSet::new(),
            currents_lost: 0,
            hal_order: Vec::new(),
            hal_alternations: 0,
            held_run: 0,
            max_held_run: 0,
            brake_commands: 0,
            last_status: None,
            cmds: Vec::new(),
            status_epoch: 0,
            controller_starts: 0,
        }
    }

    /// Takes every queued sample: currents first (a step's command is
    /// published before the step's truth).
    pub(super) fn pump(&mut self) {
        while let Ok(Some(c)) = self.currents.take_next() {
            self.on_currents(&c);
        }
        while let Ok(Some(s)) = self.status.take_next() {
            self.on_status(&s);
        }
        while let Ok(Some(t)) = self.truth.take_next() {
            self.on_truth(&t);
        }
    }

    pub(super) fn epoch(&self) -> u32 {
        (self.epoch_end_ns.len() - 1) as u32
    }

    pub(super) fn on_truth(&mut self, t: &Truth) {
        let mut after_gap = true;
        if let Some(p) = self.last_truth {
            after_gap = t.seq != p.seq + 1;
            if t.seq < p.seq {
                self.epoch_end_ns.push(0);
                self.uncommanded_run = 0;
            } else if t.seq == p.seq {
                // Lockstep re-publication of an unchanged state.
                return;
            } else if t.seq > p.seq + 1 {
                self.truth_lost += t.seq - p.seq - 1;
                self.uncommanded_run = 0;
            }
        }
        self.last_truth = Some(*t);
        let q: [f64; N] = t.q[..N].try_into().unwrap();
        let q0 = *self.q_start.get_or_insert(q);
        let dev = q
            .iter()
            .zip(&q0)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        self.max_dev = self.max_dev.max(dev);
        let braked = t.flags & Readings::BRAKES_ENGAGED != 0;
        let uncommanded = t.flags & Readings::UNCOMMANDED != 0;
        if self.lockstep {
            self.uncommanded_lockstep += u64::from(uncommanded);
        } else if uncommanded && !braked {
            self.uncommanded_free += 1;
            self.uncommanded_run += 1;
            self.max_uncommanded_run = self.max_uncommanded_run.max(self.uncommanded_run);
            let qd = t.qd[..N].iter().fold(0.0, |m: f64, v| m.max(v.abs()));
            self.max_uncommanded_qd = self.max_uncommanded_qd.max(qd);
        } else {
            self.uncommanded_run = 0;
        }
        let epoch = self.epoch();
        *self.epoch_end_ns.last_mut().unwrap() = t.device_time_ns;
        self.steps.push(Step {
            epoch,
            seq: t.seq,
            t_ns: t.device_time_ns,
            braked,
            uncommanded,
            after_gap,
        });
    }

    pub(super) fn on_currents(&mut self, c: &Currents) {
        let id = c.hal_instance_id;
        if c.readings_seq > 0 {
            if c.readings_seq < self.last_readings_seq {
                self.cur_epoch += 1;
            } else if let Some(unseen) = match self.last_cur.get(&id) {
                Some(&last) => c.seq.checked_sub(last + 1).filter(|&n| n > 0),
                // A new HAL's first samples may go out before the test's
                // subscriber is connected to its publisher.
                None => c.seq.checked_sub(1).filter(|&n| n > 0),
            } {
                // Samples not seen: the steps between are not verifiable.
                self.currents_lost += unseen;
                for r in self.last_readings_seq + 1..c.readings_seq {
                    self.unverified.insert((self.cur_epoch, r));
                }
            }
            self.last_readings_seq = c.readings_seq;
            self.answered.insert((self.cur_epoch, c.readings_seq));
        }
        self.last_cur.insert(id, c.seq);
        if id != self.last_cur_hal {
            if self.hal_order.contains(&id) {
                self.hal_alternations += 1;
            } else {
                self.hal_order.push(id);
            }
            self.last_cur_hal = id;
            self.held_run = 0;
        }
        self.brake_commands += u64::from(c.has(Currents::BRAKE));
        if c.has(Currents::HELD) && !c.has(Currents::BRAKE) {
            self.held_run += 1;
            self.max_held_run = self.max_held_run.max(self.held_run);
        } else {
            self.held_run = 0;
        }
    }

    pub(super) fn on_status(&mut self, s: &Status) {
        self.last_status = Some(*s);
        if state(s) != ControllerState::Running {
            return;
        }
        if let Some(p) = self.cmds.last() {
            if s.device_time_ns < p.t_ns {
                self.status_epoch += 1;
            }
            if s.commands <= p.commands {
                self.controller_starts += 1;
            }
        }
        self.cmds.push(Cmd {
            epoch: self.status_epoch,
            t_ns: s.device_time_ns,
            commands: s.commands,
            hal: s.hal_instance_id,
        });
    }

    /// What one fault cost, between the controller's command `cmds[from]`
    /// (the last before the fault) and `cmds[to]` (recovered), the fault
    /// injected when `steps[step_from]` was the next step to come.
    pub(super) fn window(&self, from: usize, to: usize, step_from: usize) -> Window {
        let steps = &self.steps[step_from.min(self.steps.len())..];
        let epoch = self.cmds[from].epoch;
        // The first brake engagement after the fault on the same plant, from
        // the controller's last command before it.
        let brake_ms = steps
            .iter()
            .take_while(|st| st.epoch == epoch)
            .find(|st| st.braked)
            .and_then(|st| {
                let last = self.cmds[from..=to]
                    .iter()
                    .filter(|c| c.epoch == epoch && c.t_ns < st.t_ns)
                    .map(|c| c.t_ns)
                    .max()?;
                Some((st.t_ns - last) as f64 * 1e-6)
            });
        let last_t = self.cmds[to].t_ns;
        let to_epoch = self.cmds[to].epoch;
        let plant_uncommanded = steps
            .iter()
            .take_while(|st| st.epoch < to_epoch || st.t_ns <= last_t)
            .filter(|st| st.uncommanded)
            .count() as u64;
        let mut uncommanded = 0;
        for w in self.cmds[from..=to].windows(2) {
            let (p, s) = (w[0], w[1]);
            let between = if s.commands > p.commands {
                s.commands - p.commands - 1
            } else {
                s.commands.saturating_sub(1)
            };
            let gap = if s.epoch == p.epoch {
                ((s.t_ns - p.t_ns) / PERIOD_NS).saturating_sub(1)
            } else {
                // Across a plant restart: after the last command to the old
                // plant, and before the first to the new one.
                let old_end = self.epoch_end_ns[p.epoch as usize];
                (old_end.saturating_sub(p.t_ns) / PERIOD_NS).saturating_sub(1) + s.t_ns / PERIOD_NS
            };
            uncommanded += gap.saturating_sub(between);
        }
        Window {
            uncommanded,
            plant_uncommanded,
            brake_ms,
            restarted_plant: to_epoch != epoch,
        }
    }

    /// Lockstep: every step answers a current command seen on the bus.
    /// Returns (steps verified, steps without a command).
    pub(super) fn check_commands(&self) -> (u64, Vec<(u32, u64)>) {
        let mut verified = 0;
        let mut missing = Vec::new();
        // Rarely the test's subscriber receives nothing from a restarted
        // HAL's publisher (the plant does: it steps). The periods that HAL
        // answered (its statuses, plus its watchdog) are not verifiable.
        let mut unseen: HashMap<(u32, u64), (u64, u64)> = HashMap::new();
        for c in &self.cmds {
            if !self.hal_order.contains(&c.hal) {
                let r = c.t_ns / PERIOD_NS + 1;
                let e = unseen.entry((c.epoch, c.hal)).or_insert((r, r));
                e.0 = e.0.min(r);
                e.1 = e.1.max(r);
            }
        }
        let by_unseen_hal = |(epoch, r): (u32, u64)| {
            unseen
                .iter()
                .any(|(&(e, _), &(lo, hi))| e == epoch && r + 1 >= lo && r <= hi + HAL_WATCHDOG + 1)
        };
        for s in &self.steps {
            // A queue overflow drops the oldest samples of each stream: a
            // step whose predecessor's truth was dropped may have lost its
            // command too; a step after a seen one cannot (currents are
            // taken first).
            if s.seq < 2 || s.after_gap {
                continue;
            }
            let key = (s.epoch, s.seq - 1);
            // Its command was published before the step, but perhaps after
            // the last take from the currents queue: checked next time.
            let pending = s.epoch > self.cur_epoch
                || (s.epoch == self.cur_epoch && key.1 > self.last_readings_seq);
            if pending {
                continue;
            }
            if self.answered.contains(&key) {
                verified += 1;
            } else if !self.unverified.contains(&key) && !by_unseen_hal(key) {
                missing.push(key);
            }
        }
        (verified, missing)
    }

    /// The invariants that hold at every moment of every case.
    pub(super) fn assert_invariants(&self, context: &str) {
        assert!(
            self.max_dev <= HOLD_TOL,
            "link moved {} rad from the start pose\n{context}",
            self.max_dev
        );
        assert_eq!(
            self.hal_alternations, 0,
            "an old HAL drove the arm again after another took over (HALs {:x?})\n{context}",
            self.hal_order
        );
        assert!(
            self.max_held_run < HAL_WATCHDOG,
            "a HAL held its current for {} periods (watchdog {HAL_WATCHDOG})\n{context}",
            self.max_held_run
        );
        if self.lockstep {
            assert_eq!(
                self.uncommanded_lockstep, 0,
                "lockstep plant stepped without a command\n{context}"
            );
            let (_, missing) = self.check_commands();
            assert!(
                missing.is_empty(),
                "{} plant steps without a current command behind them, first (plant, readings seq) {:?}\n{context}",
                missing.len(),
                &missing[..missing.len().min(5)]
            );
        } else {
            assert!(
                self.max_uncommanded_run <= PLANT_BRAKE_PERIODS,
                "the plant stepped {} periods without a command before braking (timeout {PLANT_BRAKE_PERIODS})\n{context}",
                self.max_uncommanded_run
            );
            assert!(
                self.max_uncommanded_qd <= UNCOMMANDED_QD_TOL,
                "link speed {} rad/s while stepping without a command\n{context}",
                self.max_uncommanded_qd
            );
        }
    }
}
