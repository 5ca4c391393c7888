//! Scheduled configuration changes (`controller --changes FILE`): each
//! entry's law is built when the process starts, through the checks a live
//! change goes through, and offered to the [`ControlNode`] in the period
//! whose sensor sample reaches the entry's device time, as a live change
//! is: taken over and blended in. A scripted experiment (`pliant demo`'s
//! friction observer off) changes gains at a known period, so its run is a
//! function of its inputs.
//!
//! The loop neither builds nor frees a law: every law is built here at
//! start, and the one a change replaces is kept in the change's slot until
//! the process ends. The live-configuration thread does not see these
//! changes (`pliant config show --live` shows the start configuration and
//! the live changes).

use controller::{ControllerConfig, Law};
use model::Model;

use crate::live::build_change;
use crate::{ControlNode, LawOutcome};

/// The changes of a run, in time order, and what became of them.
pub(crate) struct Changes<L> {
    /// Device time (ns) and the law to offer; after its handover the law
    /// it replaced (or the refused one), kept until the process ends.
    entries: Vec<(u64, Option<Box<L>>)>,
    /// The entry to offer next.
    next: usize,
    /// An entry's law was offered and its outcome is not yet taken.
    pending: bool,
    /// Changes taken over (applied, or at once while not running).
    pub(crate) taken: u64,
    /// Changes the node refused at their period (the new law would not
    /// start or refused the goal).
    pub(crate) refused: u64,
}

impl<L: Law> Changes<L> {
    /// No changes.
    pub(crate) fn none() -> Self {
        Self {
            entries: Vec::new(),
            next: 0,
            pending: false,
            taken: 0,
            refused: 0,
        }
    }

    /// Builds every entry of `path` over `config` (the configuration the
    /// process starts with) by `make`; an error names the file, the line
    /// and what is wrong.
    pub(crate) fn load<E, F>(
        path: &std::path::Path,
        make: &F,
        model: &Model,
        config: &ControllerConfig,
        laws: &[&str],
    ) -> anyhow::Result<Self>
    where
        F: Fn(&ControllerConfig, Model) -> Result<L, E>,
        E: std::fmt::Display,
    {
        let entries = wire::schedule::load_changes(path)?;
        let mut out = Self::none();
        for (i, e) in entries.iter().enumerate() {
            let (_, law) = build_change(make, model, config, laws, &e.controller)
                .map_err(|why| anyhow::anyhow!("{}:{}: {why}", path.display(), i + 1))?;
            out.entries.push((e.at_device_time_ns, Some(Box::new(law))));
        }
        Ok(out)
    }

    /// [`Changes::load`] of `path` (`--changes`), none without one.
    pub(crate) fn from_file<E, F>(
        path: Option<&std::path::Path>,
        make: &F,
        model: &Model,
        config: &ControllerConfig,
        laws: &[&str],
    ) -> anyhow::Result<Self>
    where
        F: Fn(&ControllerConfig, Model) -> Result<L, E>,
        E: std::fmt::Display,
    {
        match path {
            Some(p) => {
                use anyhow::Context as _;
                Self::load(p, make, model, config, laws).context("--changes")
            }
            None => Ok(Self::none()),
        }
    }

    /// What became of the changes, for the process's last line.
    pub(crate) fn summary(&self) -> String {
        format!(
            "; scheduled changes {} taken, {} refused, {} not reached",
            self.taken,
            self.refused,
            self.remaining()
        )
    }

    /// Entries not yet taken over.
    pub(crate) fn remaining(&self) -> usize {
        self.entries.len() - self.next
    }

    /// At a period boundary, before the sample at `device_time_ns` is
    /// answered: offers the next entry if it is due and no handover is
    /// under way (else it waits for a later period). Allocates nothing.
    pub(crate) fn offer(&mut self, cn: &mut ControlNode<L>, device_time_ns: u64) {
        if self.pending || cn.handover_pending() {
            return;
        }
        let Some((at, slot)) = self.entries.get_mut(self.next) else {
            return;
        };
        if *at > device_time_ns {
            return;
        }
        let Some(law) = slot.take() else { return };
        match cn.offer_law(law) {
            Ok(()) => self.pending = true,
            // A live change's outcome is still waiting: try next period.
            Err(law) => *slot = Some(law),
        }
    }

    /// After the command: takes the outcome of the entry offered, once it
    /// is known (after the blend while running), and keeps the law it
    /// gives back. Called before the live lanes collect, so a live change
    /// never takes a scheduled change's outcome. Frees nothing.
    pub(crate) fn collect(&mut self, cn: &mut ControlNode<L>) {
        if !self.pending {
            return;
        }
        let Some(outcome) = cn.take_law_outcome() else {
            return;
        };
        let kept = match outcome {
            LawOutcome::Applied { old, .. } | LawOutcome::Deferred { old } => {
                self.taken += 1;
                old
            }
            LawOutcome::Refused { new, .. } => {
                self.refused += 1;
                new
            }
        };
        self.entries[self.next].1 = Some(kept);
        self.next += 1;
        self.pending = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller::Controller;
    use wire::{BackendKind, Sensors};

    const MS: u64 = 1_000_000;

    fn sample(k: u64, q: &[f64]) -> Sensors {
        let mut s = Sensors::new(7, BackendKind::Sim).unwrap();
        s.hal_instance_id = 1;
        s.seq = k;
        s.device_time_ns = k * MS;
        s.q_s_mut().copy_from_slice(q);
        s
    }

    /// One period of the loop: the changes offered, the sample answered,
    /// the outcome collected.
    fn period(c: &mut Changes<Controller>, cn: &mut ControlNode<Controller>, k: u64, q: &[f64]) {
        let s = sample(k, q);
        c.offer(cn, s.device_time_ns);
        cn.on_sensors(&s, k * MS).unwrap();
        c.collect(cn);
    }

    #[test]
    fn each_change_is_taken_over_at_its_period_and_kept_after() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("changes.jsonl");
        let e = |at, text: &str| wire::schedule::ScheduledChange {
            at_device_time_ns: at,
            controller: text.into(),
        };
        std::fs::write(
            &path,
            wire::schedule::to_lines(&[e(5 * MS, "[gains]\nkl = 0.0\n"), e(6 * MS, "")]),
        )
        .unwrap();
        let model = model::Model::gen3();
        let config = ControllerConfig::gen3_default();
        let mut c: Changes<Controller> =
            Changes::load(&path, &Controller::new, &model, &config, &[]).unwrap();
        assert_eq!(c.remaining(), 2);
        let mut cn = ControlNode::new(Controller::new(&config, model).unwrap(), 50).unwrap();
        let q = [0.0, 0.26, 3.0, -2.27, 0.0, 0.96, 1.5];
        for k in 1..5 {
            period(&mut c, &mut cn, k, &q);
            assert!(!cn.handover_pending(), "period {k}");
        }
        let kl = |cn: &ControlNode<Controller>| cn.controller().params().kl[(0, 0)];
        assert!(kl(&cn) > 0.0);
        // Due at 5 ms: taken over in that period, blended in after.
        period(&mut c, &mut cn, 5, &q);
        assert!(cn.handover_pending());
        assert_eq!(kl(&cn), 0.0);
        let mut k = 6;
        while c.taken < 1 {
            period(&mut c, &mut cn, k, &q);
            k += 1;
            assert!(k < 5_000, "the first change never ended its blend");
        }
        // The second, due at 6 ms, waited for the first's blend to end.
        assert_eq!(c.remaining(), 1);
        period(&mut c, &mut cn, k, &q);
        assert!(cn.handover_pending() && kl(&cn) > 0.0);
        assert_eq!(c.refused, 0);
    }

    #[test]
    fn a_bad_change_stops_the_start_naming_its_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("changes.jsonl");
        std::fs::write(
            &path,
            "{\"at_device_time_ns\":1,\"controller\":\"\"}\n{\"at_device_time_ns\":2,\"controller\":\"dt = 0.002\"}\n",
        )
        .unwrap();
        let r: anyhow::Result<Changes<Controller>> = Changes::load(
            &path,
            &Controller::new,
            &model::Model::gen3(),
            &ControllerConfig::gen3_default(),
            &[],
        );
        let m = r.err().unwrap().to_string();
        assert!(
            m.contains("changes.jsonl:2:") && m.contains("controller.dt"),
            "{m}"
        );
    }
}
