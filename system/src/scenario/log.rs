//! The samples of one run by device time: truth every period, status
//! where the controller answered.

use std::collections::BTreeMap;
use std::collections::btree_map::Entry;

use anyhow::{Context, Result, bail};
use wire::{Status, Truth};

/// The run's session read its truth or status samples too slowly (the
/// subscriber's queue, 256 periods, overflowed while its thread waited for
/// a CPU): the log has a hole, the run is incomplete. The run is
/// deterministic, so running it again gives the same result
/// ([`super::run()`] does, up to [`super::MAX_ATTEMPTS`] starts).
#[derive(Debug, Clone, thiserror::Error)]
#[error(
    "truth or status samples lost between device times {from_ns} and {to_ns} ns (the session read them too slowly): the run is incomplete"
)]
pub struct SamplesLost {
    /// The last sample before the hole, ns of device time.
    pub from_ns: u64,
    /// The first sample after it, ns.
    pub to_ns: u64,
}

/// The samples of one run by device time.
pub struct Log {
    /// Control period, ns.
    pub dt_ns: u64,
    /// Truth samples, one per period from device time 0, in order.
    pub truth: Vec<Truth>,
    /// Status samples by device time (the one of the period's command).
    pub status: BTreeMap<u64, Status>,
}

impl Log {
    /// Orders `truth` and `status` as received (re-publications of a
    /// period dropped); an error when a period is missing (the session lost
    /// samples) or the log does not reach `end_ns`.
    pub fn new(dt_ns: u64, truth: &[Truth], status: &[Status], end_ns: u64) -> Result<Log> {
        let mut t: Vec<Truth> = Vec::with_capacity(truth.len());
        for s in truth {
            match t.last() {
                Some(l) if s.device_time_ns <= l.device_time_ns => continue,
                Some(l) if s.device_time_ns != l.device_time_ns + dt_ns => {
                    return Err(SamplesLost {
                        from_ns: l.device_time_ns,
                        to_ns: s.device_time_ns,
                    }
                    .into());
                }
                _ => t.push(*s),
            }
        }
        let first = t.first().map(|s| s.device_time_ns).unwrap_or(u64::MAX);
        let last = t.last().map(|s| s.device_time_ns).unwrap_or(0);
        if first > 0 && first != u64::MAX {
            // The plant's first period is at device time 0.
            return Err(SamplesLost {
                from_ns: 0,
                to_ns: first,
            }
            .into());
        }
        if first == u64::MAX || last < end_ns {
            bail!(
                "the truth samples cover device times {first}..{last} ns: accepted a run covering 0..{end_ns}"
            );
        }
        // The controller numbers its status samples: a gap in `seq` is a
        // sample the session lost (its queue overflowed), which would drop
        // that period's row from a trace.
        let mut st = BTreeMap::new();
        let mut prev: Option<&Status> = None;
        for s in status {
            if let Some(p) = prev
                && s.seq > p.seq + 1
            {
                return Err(SamplesLost {
                    from_ns: p.device_time_ns,
                    to_ns: s.device_time_ns,
                }
                .into());
            }
            prev = Some(s);
            // Per period the status of its command: before the first
            // sensor sample the controller sends idle statuses stamped
            // with device time 0 too, how many depends on the wall clock.
            match st.entry(s.device_time_ns) {
                Entry::Vacant(e) => {
                    e.insert(*s);
                }
                Entry::Occupied(mut e) if s.commands > e.get().commands => {
                    e.insert(*s);
                }
                Entry::Occupied(_) => {}
            }
        }
        Ok(Log {
            dt_ns,
            truth: t,
            status: st,
        })
    }

    /// The truth of the period at device time `at_ns`.
    pub fn truth_at(&self, at_ns: u64) -> Result<&Truth> {
        let first = self.truth[0].device_time_ns;
        let k = at_ns
            .checked_sub(first)
            .map(|d| (d / self.dt_ns) as usize)
            .context("before the first truth sample")?;
        let s = self.truth.get(k).context("after the last truth sample")?;
        if s.device_time_ns != at_ns {
            bail!("no truth sample at device time {at_ns} ns (period grid)");
        }
        Ok(s)
    }

    /// The controller's status of the period at device time `at_ns`.
    pub fn status_at(&self, at_ns: u64) -> Result<&Status> {
        self.status
            .get(&at_ns)
            .with_context(|| format!("no controller status at device time {at_ns} ns"))
    }

    /// The truth samples of device times `from_ns..=to_ns`.
    pub fn window(&self, from_ns: u64, to_ns: u64) -> impl Iterator<Item = &Truth> {
        self.truth
            .iter()
            .filter(move |s| (from_ns..=to_ns).contains(&s.device_time_ns))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const END_NS: u64 = 21_200 * MS;

    fn truths(times_ms: impl Iterator<Item = u64>) -> Vec<Truth> {
        times_ms
            .map(|t| {
                let mut s = Truth::new(7).unwrap();
                s.device_time_ns = t * MS;
                s
            })
            .collect()
    }

    #[test]
    fn a_whole_log_is_taken_and_re_publications_dropped() {
        let end = END_NS / MS;
        let mut t = truths(0..=end);
        // The plant re-publishes a period while it waits: the same time again.
        t.insert(1, t[0]);
        let log = Log::new(MS, &t, &[], END_NS).unwrap();
        assert_eq!(log.truth.len() as u64, end + 1);
        assert_eq!(log.truth_at(2_200 * MS).unwrap().device_time_ns, 2_200 * MS);
        assert!(log.truth_at(END_NS + MS).is_err());
        assert!(log.truth_at(2_200 * MS + 1).is_err());
        assert_eq!(log.window(10 * MS, 12 * MS).count(), 3);
    }

    #[test]
    fn a_gap_in_the_status_numbers_is_samples_lost() {
        let end = END_NS / MS;
        let t = truths(0..=end);
        let status = |seqs: &[u64]| -> Vec<Status> {
            seqs.iter()
                .map(|&k| {
                    let mut s =
                        Status::new(7, wire::ControllerState::Running, wire::ControlMode::Joint)
                            .unwrap();
                    s.seq = k;
                    s.device_time_ns = k * MS;
                    s
                })
                .collect()
        };
        let log = Log::new(MS, &t, &status(&[1, 2, 3, 4]), END_NS).unwrap();
        assert_eq!(log.status_at(3 * MS).unwrap().seq, 3);
        // Idle statuses at device time 0 before the first command: the
        // command's status is the period's, however many came first.
        let mut first = status(&[1, 2, 3, 4]);
        for (k, s) in first.iter_mut().enumerate() {
            s.device_time_ns = 0;
            s.commands = u64::from(k == 3);
        }
        let log = Log::new(MS, &t, &first, END_NS).unwrap();
        assert_eq!(log.status_at(0).unwrap().seq, 4);
        assert!(log.status_at(5 * MS).is_err());
        let e = Log::new(MS, &t, &status(&[1, 2, 5, 6]), END_NS)
            .err()
            .unwrap();
        let lost = e.downcast_ref::<SamplesLost>().expect("SamplesLost");
        assert_eq!((lost.from_ns, lost.to_ns), (2 * MS, 5 * MS));
    }

    #[test]
    fn a_hole_or_a_late_start_is_samples_lost() {
        let end = END_NS / MS;
        let holed = truths((0..=end).filter(|t| !(500..800).contains(t)));
        let e = Log::new(MS, &holed, &[], END_NS).err().unwrap();
        let lost = e.downcast_ref::<SamplesLost>().expect("SamplesLost");
        assert_eq!((lost.from_ns, lost.to_ns), (499 * MS, 800 * MS));
        let late = truths(300..=end);
        let e = Log::new(MS, &late, &[], END_NS).err().unwrap();
        assert!(e.is::<SamplesLost>(), "{e}");
        let short = truths(0..end);
        let e = Log::new(MS, &short, &[], END_NS).err().unwrap();
        assert!(!e.is::<SamplesLost>() && e.to_string().contains("accepted a run covering"));
        let e = Log::new(MS, &[], &[], END_NS).err().unwrap();
        assert!(!e.is::<SamplesLost>(), "{e}");
    }
}
