//! The conformance suite ([`hal::conformance`]) against the `franka`
//! backend on its emulator, protocols 5 and 10; the arm's ownership token
//! on a private iceoryx2 prefix.
//!
//! What "the device was sent" means here: each command the robot took
//! (τ_J,d + g(q), the torque the arm got), and, while no motion runs, the
//! robot's own hold of the arm (zero torque, safe): the Franka protocol
//! has no command outside a motion, and the robot holds the arm itself
//! there, which is this backend's safe state.

use std::time::{Duration, Instant};

use franka_emulator::Emulator;
use hal::conformance::{self, Applied, Rig};
use hal::new_instance_id;
use hal::registry::OpenError;
use hal_franka::{FrankaHal, Version};
use wire::BackendKind;
use wire::ipc::{self, IpcNode};
use wire::service::Namespace;

use crate::common;

struct FrankaRig {
    emu: Emulator,
    node: IpcNode,
    robot: Namespace,
    /// Commands of the emulator's log already reported.
    seen: usize,
}

impl Rig for FrankaRig {
    type Hal = FrankaHal;

    fn open(&mut self) -> Result<FrankaHal, OpenError> {
        Ok(common::open(&self.emu, new_instance_id())?)
    }

    fn next_applied(&mut self, timeout: Duration) -> Option<Applied> {
        let give_up = Instant::now() + timeout;
        let states0 = self.emu.stats().states_sent;
        loop {
            let log = self.emu.log();
            if log.len() > self.seen {
                let a = log[self.seen];
                self.seen += 1;
                return Some(Applied {
                    tau: a.tau.to_vec(),
                    safe: a.finished,
                });
            }
            // Two states later (the robot's clock has run on, a closing
            // connection has been seen): a connected robot with no motion
            // holds the arm itself.
            if self.emu.stats().states_sent >= states0 + 2
                && self.emu.connected()
                && !self.emu.running()
            {
                return Some(Applied {
                    tau: vec![0.0; 7],
                    safe: true,
                });
            }
            if Instant::now() > give_up {
                return None;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }

    fn started(&mut self) {
        self.seen = self.emu.log().len();
    }

    fn kind(&self) -> BackendKind {
        BackendKind::Real
    }

    fn ipc(&self) -> (&IpcNode, &Namespace) {
        (&self.node, &self.robot)
    }

    fn check_released(&mut self) -> Result<(), String> {
        let give_up = Instant::now() + Duration::from_secs(2);
        while self.emu.running() || self.emu.connected() {
            if Instant::now() > give_up {
                return Err(format!(
                    "the robot still runs a motion ({}) or has the client ({})",
                    self.emu.running(),
                    self.emu.connected()
                ));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        Ok(())
    }
}

fn suite(v: Version) {
    let pid = std::process::id();
    let prefix = format!("pliant_conffranka{}_{pid}_", v.number());
    let mut config = ipc::config(None).unwrap();
    ipc::set_prefix(&mut config, &prefix).unwrap();
    let guard = ipc::PrefixGuard::new(&config);
    {
        let mut rig = FrankaRig {
            emu: common::emulator(v),
            node: ipc::open_node("hal-under-test", &config).unwrap(),
            robot: Namespace::new(&format!("conffranka{}-{pid}", v.number())).unwrap(),
            seen: 0,
        };
        let failures = conformance::check_all(&mut rig);
        assert!(
            failures.is_empty(),
            "protocol {v}: conformance failures:\n{}",
            failures
                .iter()
                .map(|f| f.to_string())
                .collect::<Vec<_>>()
                .join("\n")
        );
        let st = rig.emu.stats();
        assert!(rig.seen > 10, "the checks drove the robot: {st:?}");
        assert_eq!(st.reflexes, 0, "{st:?}");
    }
    // SAFETY: the prefix is this test's; its nodes are dropped.
    unsafe { ipc::remove_global_segment(&config) };
    drop(guard);
}

#[test]
fn the_franka_backend_passes_the_conformance_suite_on_protocol_5() {
    suite(Version::V5);
}

#[test]
fn the_franka_backend_passes_the_conformance_suite_on_protocol_10() {
    suite(Version::V10);
}
