//! The conformance suite ([`hal::conformance`]) against the `kortex`
//! backend on its emulator (embedded physics, loopback sockets); the arm's
//! ownership token on a private iceoryx2 prefix.

use std::net::{IpAddr, Ipv4Addr};
use std::path::Path;
use std::time::{Duration, Instant};

use hal::Actuators;
use hal::conformance::{self, Applied, Rig};
use hal::registry::OpenError;
use hal_kortex::messages::{ControlMode, ServoingMode};
use hal_kortex::{KortexConfig, KortexHal};
use kortex_emulator::{Emulator, EmulatorConfig};
use wire::BackendKind;
use wire::ipc::{self, IpcNode};
use wire::service::Namespace;

struct KortexRig {
    emu: Emulator,
    node: IpcNode,
    robot: Namespace,
    k_t: Vec<f64>,
    /// Refreshes of the emulator's log already reported.
    seen: usize,
}

impl Rig for KortexRig {
    type Hal = KortexHal;

    fn open(&mut self) -> Result<KortexHal, OpenError> {
        let cfg = KortexConfig {
            tcp_port: self.emu.tcp_addr().port(),
            udp_port: self.emu.udp_addr().port(),
            // No re-sends however loaded the machine: each refresh the log
            // shows is one write, hold or safe state.
            reply_timeout: Duration::from_secs(2),
            device_timeout: Duration::from_secs(5),
            ..KortexConfig::new(IpAddr::V4(Ipv4Addr::LOCALHOST))
        };
        Ok(KortexHal::open(cfg, Actuators::gen3())?)
    }

    fn next_applied(&mut self, timeout: Duration) -> Option<Applied> {
        let give_up = Instant::now() + timeout;
        loop {
            let log = self.emu.log();
            if log.len() > self.seen {
                let r = &log[self.seen];
                self.seen += 1;
                let safe = self
                    .emu
                    .stats()
                    .control_modes
                    .iter()
                    .all(|m| *m == ControlMode::Position);
                let tau = r
                    .current_motor
                    .iter()
                    .zip(&self.k_t)
                    .map(|(i, k)| f64::from(*i) * k)
                    .collect();
                return Some(Applied { tau, safe });
            }
            if Instant::now() > give_up {
                return None;
            }
            std::thread::sleep(Duration::from_millis(1));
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
        let st = self.emu.stats();
        if st.servoing_mode == Some(ServoingMode::SingleLevel)
            && st.control_modes.iter().all(|m| *m == ControlMode::Position)
        {
            Ok(())
        } else {
            Err(format!(
                "the arm is not back in single-level servoing and position mode: {:?} {:?}",
                st.servoing_mode, st.control_modes
            ))
        }
    }
}

fn leftovers(prefix: &str) -> Vec<String> {
    let mut found = Vec::new();
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        scan(Path::new(dir), prefix, &mut found);
    }
    found
}

fn scan(dir: &Path, prefix: &str, found: &mut Vec<String>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with(prefix) {
            found.push(e.path().display().to_string());
        } else if e.path().is_dir() {
            scan(&e.path(), prefix, found);
        }
    }
}

#[test]
fn the_kortex_backend_passes_the_conformance_suite_on_its_emulator() {
    let pid = std::process::id();
    let prefix = format!("pliant_confkortex_{pid}_");
    let mut config = ipc::config(None).unwrap();
    ipc::set_prefix(&mut config, &prefix).unwrap();
    let guard = ipc::PrefixGuard::new(&config);
    {
        let emu = Emulator::start(EmulatorConfig::gen3_loopback()).unwrap();
        let mut rig = KortexRig {
            emu,
            node: ipc::open_node("hal-under-test", &config).unwrap(),
            robot: Namespace::new(&format!("confkortex-{pid}")).unwrap(),
            k_t: Actuators::gen3().torque_constant().to_vec(),
            seen: 0,
        };
        let failures = conformance::check_all(&mut rig);
        assert!(
            failures.is_empty(),
            "conformance failures:\n{}",
            failures
                .iter()
                .map(|f| f.to_string())
                .collect::<Vec<_>>()
                .join("\n")
        );
        assert!(
            rig.seen > 20,
            "the checks drove the emulator ({} refreshes)",
            rig.seen
        );
        assert!(!rig.emu.stats().faulted, "{:?}", rig.emu.stats());
    }
    // SAFETY: the prefix is this test's; its nodes are dropped.
    let existed = unsafe { ipc::remove_global_segment(&config) };
    assert!(existed);
    drop(guard);
    let left = leftovers(&prefix);
    assert!(left.is_empty(), "left behind: {left:?}");
}
