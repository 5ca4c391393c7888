use std::time::{Duration, Instant};

/// Polls `f` every millisecond until it returns `Some`, for at most
/// `timeout` (a watchdog, never reached when the system under test works);
/// then panics with `what()`, which may describe the state (a child's stderr).
pub fn wait_for<T>(
    timeout: Duration,
    what: impl Fn() -> String,
    mut f: impl FnMut() -> Option<T>,
) -> T {
    let end = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < end, "not within {timeout:?}: {}", what());
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// [`wait_for`] with a condition: returns once `cond()` holds.
pub fn wait_until(timeout: Duration, what: impl Fn() -> String, mut cond: impl FnMut() -> bool) {
    wait_for(timeout, what, || cond().then_some(()))
}
