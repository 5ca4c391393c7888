//! Input timeouts: how long an input may stay silent.

/// Silence detector for one input: fed when the input shows life, expired
/// once it has been silent longer than `timeout_ns`. Disarmed until first
/// fed (an input is not expected before it first appeared). Integer
/// CLOCK_MONOTONIC nanoseconds; no allocation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Watchdog {
    timeout_ns: u64,
    /// Since when the input is due, ns (None: disarmed).
    due_since_ns: Option<u64>,
}

impl Watchdog {
    /// A disarmed watchdog with this timeout, ns.
    pub fn new(timeout_ns: u64) -> Self {
        Self {
            timeout_ns,
            due_since_ns: None,
        }
    }

    /// The timeout, ns.
    pub fn timeout_ns(&self) -> u64 {
        self.timeout_ns
    }

    /// The input showed life at `now_ns`: silence counts from there.
    pub fn feed(&mut self, now_ns: u64) {
        self.due_since_ns = Some(now_ns);
    }

    /// Silence counts from `now_ns` unless it already counts from later.
    pub fn feed_no_earlier(&mut self, now_ns: u64) {
        if let Some(d) = &mut self.due_since_ns {
            *d = (*d).max(now_ns);
        }
    }

    /// Fed at least once.
    pub fn armed(&self) -> bool {
        self.due_since_ns.is_some()
    }

    /// When the input counts as lost, ns (None while disarmed).
    pub fn deadline_ns(&self) -> Option<u64> {
        self.due_since_ns.map(|d| d.saturating_add(self.timeout_ns))
    }

    /// The silence so far, ns, when it exceeds the timeout at `now_ns`.
    pub fn expired(&self, now_ns: u64) -> Option<u64> {
        let silent = now_ns.saturating_sub(self.due_since_ns?);
        (silent > self.timeout_ns).then_some(silent)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expires_only_after_the_timeout_once_fed() {
        let mut w = Watchdog::new(100);
        assert_eq!(w.expired(1_000_000), None, "disarmed");
        w.feed(1_000);
        assert_eq!(w.deadline_ns(), Some(1_100));
        assert_eq!(w.expired(1_100), None);
        assert_eq!(w.expired(1_101), Some(101));
        w.feed_no_earlier(900);
        assert_eq!(w.deadline_ns(), Some(1_100), "not moved earlier");
        w.feed_no_earlier(1_050);
        assert_eq!(w.expired(1_101), None);
    }
}
