//! The session table and the robot's connection inactivity watchdog.
//!
//! Each `CreateSession` carries a `CreateSessionInfo` whose
//! `connection_inactivity_timeout` (ms, 0: none) is the robot-side
//! watchdog: once the session that put the arm in low-level servoing has
//! been silent on TCP for longer, the robot stops what it started. The
//! emulator does the same, and treats a TCP connection that ends without
//! `CloseSession` like a session that went silent.

use std::time::{Duration, Instant};

use hal_kortex::messages::{ControlMode, ServoingMode};

use super::Inner;

/// Which transport a session was opened on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Transport {
    /// The UDP socket (the cyclic transport has no connection).
    Udp,
    /// The TCP connection with this id (numbered in accept order).
    Tcp(u64),
}

/// One open session.
#[derive(Debug, Clone, Copy)]
struct Session {
    id: u16,
    transport: Transport,
    /// `connection_inactivity_timeout`; `None` for 0 (no watchdog).
    timeout: Option<Duration>,
    /// When its last request arrived (on TCP: any call, KeepAlive included).
    last_frame: Instant,
}

/// The open sessions, in opening order.
#[derive(Debug)]
pub(super) struct Sessions {
    open: Vec<Session>,
    next_id: u16,
}

impl Sessions {
    /// No session yet; ids start at 1 (0 means "no session" in a header).
    pub(super) fn new() -> Self {
        Self {
            open: Vec::new(),
            next_id: 1,
        }
    }

    /// Opens a session on `transport` whose connection inactivity timeout
    /// is `timeout_ms` (ms, 0: none); returns its id.
    pub(super) fn open(&mut self, transport: Transport, timeout_ms: u32, now: Instant) -> u16 {
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1).max(1);
        self.open.push(Session {
            id,
            transport,
            timeout: (timeout_ms > 0).then(|| Duration::from_millis(u64::from(timeout_ms))),
            last_frame: now,
        });
        id
    }

    /// Closes session `id` (no-op when not open).
    pub(super) fn close(&mut self, id: u16) {
        self.open.retain(|s| s.id != id);
    }

    /// Is session `id` open?
    pub(super) fn contains(&self, id: u16) -> bool {
        self.open.iter().any(|s| s.id == id)
    }

    /// Open sessions.
    pub(super) fn len(&self) -> usize {
        self.open.len()
    }

    /// No session open?
    pub(super) fn is_empty(&self) -> bool {
        self.open.is_empty()
    }

    /// A request on session `id` arrived at `now`.
    pub(super) fn touch(&mut self, id: u16, now: Instant) {
        if let Some(s) = self.open.iter_mut().find(|s| s.id == id) {
            s.last_frame = now;
        }
    }

    /// Has session `id` been silent for longer than its connection
    /// inactivity timeout at `now`? False when it has none or is not open.
    fn expired(&self, id: u16, now: Instant) -> bool {
        self.open.iter().any(|s| {
            s.id == id
                && s.timeout
                    .is_some_and(|t| now.saturating_duration_since(s.last_frame) > t)
        })
    }
}

impl Inner {
    /// The watchdog, from a thread that wakes at least every
    /// [`super::WATCHDOG_POLL`]: when the session that put the arm in
    /// low-level servoing has been silent on TCP beyond its connection
    /// inactivity timeout, the arm goes back to the robot's own control
    /// ([`Inner::revert_to_position`]), the timeout is counted and the
    /// session closed. No allocation.
    pub(super) fn check_watchdog(&mut self, now: Instant) {
        let Some(id) = self.servoing_session else {
            return;
        };
        if self.stats.servoing_mode == Some(ServoingMode::LowLevel)
            && self.sessions.expired(id, now)
        {
            self.revert_to_position();
            self.stats.connection_timeouts += 1;
            self.sessions.close(id);
        }
    }

    /// TCP connection `conn` ended without `CloseSession` for its sessions:
    /// they close, and if one of them was servoing the arm in low level, the
    /// arm goes back to the robot's own control. Counted once per connection
    /// that still had sessions.
    pub(super) fn connection_lost(&mut self, conn: u64) {
        let on_conn = |s: &Session| s.transport == Transport::Tcp(conn);
        if !self.sessions.open.iter().any(on_conn) {
            return;
        }
        self.stats.connections_dropped += 1;
        if let Some(id) = self.servoing_session
            && self.sessions.open.iter().any(|s| s.id == id && on_conn(s))
            && self.stats.servoing_mode == Some(ServoingMode::LowLevel)
        {
            self.revert_to_position();
        }
        self.sessions.open.retain(|s| !on_conn(s));
    }

    /// Single-level servoing and position mode on every actuator, as the
    /// robot falls back when the servoing client is gone: the arm becomes
    /// inactive (brakes on; the bridge releases the currents port on the
    /// UDP thread's next wake). A following-error fault stays set.
    fn revert_to_position(&mut self) {
        self.stats.servoing_mode = Some(ServoingMode::SingleLevel);
        self.stats.control_modes.fill(ControlMode::Position);
        self.servoing_session = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sessions_expire_only_with_a_timeout_and_after_it() {
        let t0 = Instant::now();
        let mut s = Sessions::new();
        let a = s.open(Transport::Tcp(1), 100, t0);
        let b = s.open(Transport::Udp, 0, t0);
        assert_ne!(a, b);
        assert_eq!(s.len(), 2);
        let ms = |m| t0 + Duration::from_millis(m);
        assert!(!s.expired(a, ms(100)), "at the timeout: not yet");
        assert!(s.expired(a, ms(101)));
        assert!(!s.expired(b, ms(1_000_000)), "0: no watchdog");
        s.touch(a, ms(90));
        assert!(!s.expired(a, ms(150)), "a request restarts the timeout");
        assert!(s.expired(a, ms(191)));
        s.close(a);
        assert!(!s.contains(a) && s.contains(b) && !s.is_empty());
        assert!(!s.expired(a, ms(1000)), "a closed session does not expire");
    }

    #[test]
    fn session_ids_skip_zero_when_they_wrap() {
        let t0 = Instant::now();
        let mut s = Sessions::new();
        s.next_id = u16::MAX;
        assert_eq!(s.open(Transport::Udp, 0, t0), u16::MAX);
        assert_eq!(s.open(Transport::Udp, 0, t0), 1);
    }
}
