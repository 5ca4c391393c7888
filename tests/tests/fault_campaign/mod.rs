//! Issue 12, deliverable 6: the fault campaign, with the real binaries under
//! `pliant up --restart`: 100 kill -9 of a seeded random choice of plant,
//! HAL and controller (lockstep); SIGSTOP of each process for longer than
//! its peers' watchdogs, then SIGCONT (real time); the old or the new HAL
//! killed in the middle of a `pliant swap-hal`; the plant restarted under a
//! running controller.
//!
//! What every case checks, from every truth, status and current sample the
//! test sees (counted in periods and device time, never in wall time):
//! - **A command behind every motion.** Lockstep: every plant step answers a
//!   current command a HAL published for the readings before it (the test
//!   subscribes to the currents service), and no step is flagged
//!   `UNCOMMANDED`. Real time: the plant steps without a command
//!   (`UNCOMMANDED`) with its brakes released for at most its brake timeout
//!   (10 periods), and the link barely moves meanwhile.
//! - **Brakes within the documented time.** The HAL repeats a held current
//!   for fewer than its `--watchdog` (20) periods, then commands the brakes;
//!   the device time from the controller's last command to the brakes is
//!   reported per fault.
//! - **Nothing drives the arm twice.** The HAL instances publishing currents
//!   never alternate (once a new HAL drove the arm, the old one never
//!   does again); one controller at a time (a second one is refused while
//!   the first is stalled; a stalled one resumes with its own counter).
//! - **The arm holds**: the link position stays within [`HOLD_TOL`] of the
//!   start pose throughout.
//! - **Recovery without clean-up by hand**: the test only injects the fault;
//!   the restarted (or resumed) process brings the controller's status back,
//!   and at the end nothing of the namespace is left in shared memory.
//!
//! Run with `--nocapture` to see the figures (one table row per fault class).

use std::collections::{HashMap, HashSet};
use std::time::{Duration, Instant};

use system::Connect;
use tests::{
    ChildGuard, TestNamespace, args, assert_clean, bin, child_processes, run_with_timeout,
};
use wire::ipc::Receiver;
use wire::service::{self, Buffer};
use wire::{ControllerState, Currents, HalControl, Readings, Status, Truth};

mod cases;
mod observer;
mod up;

use observer::Observer;
use up::Up;

/// Joints of the Gen3 (the default system).
const N: usize = 7;
/// Control period of the default system, ns.
const PERIOD_NS: u64 = 1_000_000;
/// The HAL's `--watchdog` default, periods.
const HAL_WATCHDOG: u64 = 20;
/// The plant's brake timeout (10 ms) in periods.
const PLANT_BRAKE_PERIODS: u64 = 10;
/// Largest link deviation from the start pose accepted at any time, rad.
const HOLD_TOL: f64 = 2e-3;
/// Largest link speed accepted while the plant steps without a command and
/// its brakes are released, rad/s.
const UNCOMMANDED_QD_TOL: f64 = 0.05;
/// Running statuses after a fault that count as recovered.
const RECOVERED_COMMANDS: usize = 100;
/// Wall-time watchdog of every wait (never asserted on: a hung case fails
/// with the supervisor's log instead of hanging CI).
const WATCHDOG: Duration = Duration::from_secs(40);

fn state(s: &Status) -> ControllerState {
    ControllerState::from_code("status", s.state).expect("state code")
}

/// One plant step as the truth showed it.
#[derive(Debug, Clone, Copy)]
struct Step {
    /// Plant instance (0 = the first plant; +1 per restart).
    epoch: u32,
    seq: u64,
    t_ns: u64,
    braked: bool,
    /// Flagged `UNCOMMANDED`: stepped with no current command at all.
    uncommanded: bool,
    /// The truth of the step before was not seen (the test's queue
    /// overflowed, or a new plant): its command may have been lost too.
    after_gap: bool,
}

/// One command of the controller as its status showed it.
#[derive(Debug, Clone, Copy)]
struct Cmd {
    /// Plant instance the answered sensors came from.
    epoch: u32,
    t_ns: u64,
    commands: u64,
    hal: u64,
}

/// What one fault cost (see [`Observer::window`]).
#[derive(Debug, Clone, Copy)]
struct Window {
    /// Plant periods stepped without a controller command (the HAL held
    /// or braked, or the plant stepped with no command at all).
    uncommanded: u64,
    /// … of which with no current command at all (`UNCOMMANDED`).
    plant_uncommanded: u64,
    /// Device time from the last controller command to the brakes, ms.
    brake_ms: Option<f64>,
    /// The plant was restarted (it starts braked).
    restarted_plant: bool,
}

/// What one fault class measured.
#[derive(Debug, Default)]
struct Figures {
    runs: u32,
    recovered: u32,
    brake_ms: Vec<f64>,
    uncommanded: Vec<u64>,
    plant_uncommanded: Vec<u64>,
    restarted_plant: bool,
}

impl Figures {
    /// A run that recovered (the caller waited for it).
    fn add(&mut self, w: Window) {
        self.runs += 1;
        self.recovered += 1;
        self.uncommanded.push(w.uncommanded);
        self.plant_uncommanded.push(w.plant_uncommanded);
        self.restarted_plant |= w.restarted_plant;
        if let Some(b) = w.brake_ms {
            self.brake_ms.push(b);
        }
    }

    /// A markdown table row.
    fn row(&self, class: &str) -> String {
        let range = |v: &[f64]| {
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = v.iter().copied().fold(0.0, f64::max);
            if v.is_empty() && self.restarted_plant {
                "(the new plant starts braked)".to_string()
            } else if v.is_empty() {
                "not engaged".to_string()
            } else if lo == hi {
                format!("{lo:.0} ms ({} runs)", v.len())
            } else {
                format!("{lo:.0}–{hi:.0} ms ({} runs)", v.len())
            }
        };
        let span = |v: &[u64]| {
            let lo = v.iter().min().copied().unwrap_or(0);
            let hi = v.iter().max().copied().unwrap_or(0);
            if lo == hi {
                format!("{lo}")
            } else {
                format!("{lo}–{hi}")
            }
        };
        format!(
            "| {class} | {} | {} | {} | {} | {} |",
            self.runs,
            self.recovered,
            range(&self.brake_ms),
            span(&self.uncommanded),
            span(&self.plant_uncommanded)
        )
    }
}

/// A small seeded generator (xorshift64*): the campaign is the same on
/// every run; `PLIANT_FAULT_SEED` picks another.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// Prints the figures of `rows` as a markdown table.
fn print_table(title: &str, rows: &[(String, Figures)]) {
    println!("{title}");
    println!(
        "| fault | runs | recovered | brakes engaged (device time after the last command) | periods without a controller command | … without any command (plant) |"
    );
    println!("|---|---|---|---|---|---|");
    for (class, f) in rows {
        println!("{}", f.row(class));
    }
}

/// A file that a HAL killed while it created or removed a port can leave:
/// its node's files, or the event file of one of its listeners (iceoryx2
/// 0.10 drops a listener's entry in the service first and its event file
/// after; killed in between, no dead-node clean-up finds the file).
fn dead_port_leftover(f: &std::path::Path) -> bool {
    // A HAL killed while it created an event service (a new HAL mid-swap)
    // leaves the service's static config too (`/tmp/iceoryx2/<prefix>….event`,
    // next to its `.event_mgmt` in /dev/shm); its service tag in the dead
    // node's directory lets the next start's dead-node clean-up remove it.
    f.starts_with("/tmp/iceoryx2/nodes")
        || (f.starts_with("/dev/shm") && f.to_string_lossy().ends_with(".event_mgmt"))
        || (f.parent() == Some(std::path::Path::new("/tmp/iceoryx2"))
            && f.to_string_lossy().ends_with(".event"))
}
