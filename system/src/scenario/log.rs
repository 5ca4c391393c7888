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
    /// Periods [`Log::status_at`] may look back for a period without a
    /// status (0: every period has one, as in lockstep).
    skips: u64,
    /// HAL clock − plant clock, ns: the median over a real-time run.
    clock_offset_ns: i64,
}

/// Periods a real-time HAL may go without a status (it skipped a state)
/// before a figure read there fails.
const STATUS_SKIP_PERIODS: u64 = 5;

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
            skips: 0,
            clock_offset_ns: 0,
        })
    }

    /// A real-time run's log, scenario time 0 at device time `t0_ns` of
    /// the HAL's clock (the controller's status, the schedules). The plant
    /// keeps its own clock: an emulated arm starts its robot clock at the
    /// plant's time, but a plant that loses periods (it does while the
    /// system starts, and on a loaded machine) falls behind it by tens of
    /// ms, by more as the run goes on. So the truth is resampled onto the
    /// HAL's clock: the truth of HAL period k is the newest the plant had
    /// published (CLOCK_MONOTONIC stamps) when the controller answered
    /// period k (its status; a period without one, a state the HAL
    /// skipped, takes the one before). Every figure then reads the arm as
    /// it was when the HAL's period ran; [`Log::status_at`] reads past a
    /// skipped status as well.
    pub fn shifted(
        dt_ns: u64,
        truth: &[Truth],
        status: &[Status],
        end_ns: u64,
        t0_ns: u64,
    ) -> Result<Log> {
        // Statuses by HAL time, then the HAL's periods from t0 on.
        let mut by_time: Vec<&Status> = status.iter().collect();
        by_time.sort_by_key(|s| (s.device_time_ns, s.stamp_ns));
        let last = by_time.last().map_or(0, |s| s.device_time_ns);
        let mut resampled = Vec::new();
        let mut offsets = Vec::new();
        let (mut si, mut ti) = (0usize, 0usize);
        let mut at = t0_ns;
        while at <= last {
            // The newest status of a period at or before `at`.
            while si + 1 < by_time.len() && by_time[si + 1].device_time_ns <= at {
                si += 1;
            }
            let Some(st) = by_time.get(si).filter(|s| s.device_time_ns <= at) else {
                at += dt_ns;
                continue;
            };
            // The newest truth published by then (truth arrives in order).
            while ti + 1 < truth.len() && truth[ti + 1].stamp_ns <= st.stamp_ns {
                ti += 1;
            }
            if let Some(tr) = truth.get(ti).filter(|t| t.stamp_ns <= st.stamp_ns) {
                let mut tr = *tr;
                offsets.push(st.device_time_ns as i64 - tr.device_time_ns as i64);
                tr.device_time_ns = at - t0_ns;
                resampled.push(tr);
            }
            at += dt_ns;
        }
        let status: Vec<Status> = status
            .iter()
            .filter(|s| s.device_time_ns >= t0_ns)
            .map(|s| {
                let mut s = *s;
                s.device_time_ns -= t0_ns;
                s
            })
            .collect();
        let mut log = Log::new(dt_ns, &resampled, &status, end_ns)?;
        log.skips = STATUS_SKIP_PERIODS;
        offsets.sort_unstable();
        log.clock_offset_ns = offsets.get(offsets.len() / 2).copied().unwrap_or(0);
        Ok(log)
    }

    /// How far the HAL's clock was ahead of the plant's, ns: the median
    /// over the run (0 in lockstep: one clock).
    pub fn clock_offset_ns(&self) -> i64 {
        self.clock_offset_ns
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

    /// The controller's status of the period at device time `at_ns` (of a
    /// [`Log::shifted`] log: the nearest within the periods a HAL may skip).
    pub fn status_at(&self, at_ns: u64) -> Result<&Status> {
        let from = at_ns.saturating_sub(self.skips * self.dt_ns);
        self.status
            .range(from..=at_ns)
            .next_back()
            .map(|(_, s)| s)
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
    fn a_shifted_log_starts_at_t0_on_the_hal_clock_and_reads_past_a_skipped_status() {
        let end = END_NS / MS;
        let (t0, ahead) = (3_000, 47);
        // The plant's period k published at wall k ms + 0.2 ms; the HAL's
        // clock 47 periods ahead, its status at wall k ms + 0.5 ms.
        let mut t = truths(0..=end + t0 + 100);
        for (k, s) in t.iter_mut().enumerate() {
            s.stamp_ns = k as u64 * MS + 200_000;
        }
        let mut status = Vec::new();
        for (seq, k) in (t0..=end + t0 + 100).filter(|k| *k != t0 + 700).enumerate() {
            let mut s =
                Status::new(7, wire::ControllerState::Running, wire::ControlMode::Joint).unwrap();
            s.seq = seq as u64 + 1;
            s.device_time_ns = k * MS;
            s.stamp_ns = (k - ahead) * MS + 500_000;
            status.push(s);
        }
        let log = Log::shifted(MS, &t, &status, END_NS, t0 * MS).unwrap();
        assert_eq!(log.clock_offset_ns(), ahead as i64 * MS as i64);
        // Scenario time 0: the HAL's t0, the plant's t0 - 47 ms.
        assert_eq!(log.truth[0].device_time_ns, 0);
        assert_eq!(
            log.truth_at(0).unwrap().stamp_ns,
            (t0 - ahead) * MS + 200_000
        );
        assert!(log.truth.len() as u64 > end);
        assert_eq!(log.status_at(699 * MS).unwrap().device_time_ns, 699 * MS);
        // No status at 700 ms (the HAL skipped that state): the one before.
        assert_eq!(log.status_at(700 * MS).unwrap().device_time_ns, 699 * MS);
        // A lockstep log has a status every period and looks nowhere else.
        let lock = Log::new(MS, &t[..=end as usize], &[], END_NS).unwrap();
        assert!(lock.status_at(0).is_err());
    }

    #[test]
    fn a_plant_that_falls_behind_is_read_on_the_hal_clock_all_the_same() {
        // The plant stalls 20 ms at wall 4 s: its period k published at
        // wall k ms before, k + 20 ms after; the HAL's clock is the wall's.
        let end = END_NS / MS;
        let t0 = 3_000;
        let mut t = truths(0..=end + t0 + 100);
        for (k, s) in t.iter_mut().enumerate() {
            let k = k as u64;
            s.stamp_ns = (if k < 4_000 { k } else { k + 20 }) * MS + 100_000;
        }
        let status: Vec<Status> = (0..=end + t0 + 100)
            .map(|k| {
                let mut s =
                    Status::new(7, wire::ControllerState::Running, wire::ControlMode::Joint)
                        .unwrap();
                s.seq = k + 1;
                s.device_time_ns = k * MS;
                s.stamp_ns = k * MS + 500_000;
                s
            })
            .collect();
        let log = Log::shifted(MS, &t, &status, END_NS, t0 * MS).unwrap();
        // The plant period shown at each HAL period, from its stamp.
        let plant_ms = |at_ms: u64| {
            let wall = log.truth_at(at_ms * MS).unwrap().stamp_ns / MS;
            if wall < 4_000 { wall } else { wall - 20 }
        };
        // Before the stall the HAL's period k shows the plant's k; after
        // it, the plant's k - 20 (what the plant had then), every period.
        assert_eq!(plant_ms(500), t0 + 500);
        assert_eq!(plant_ms(2_000), t0 + 2_000 - 20);
        assert_eq!(plant_ms(5_000), t0 + 5_000 - 20);
        assert_eq!(log.truth.len() as u64, (end + 100) + 1);
        assert_eq!(log.clock_offset_ns(), 20 * MS as i64);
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
