//! The custom backend passes the conformance suite (device: a stand-in
//! plant over real iceoryx2 services), and its calibration does what it
//! says: the measured tau_s comes out less the bias.

use std::time::Duration;

use custom_hal::{CalibratedSim, CalibratedSimHal, CalibrationOptions};
use hal::conformance::{self, Applied, Rig, StandInPlant};
use hal::registry::{Backend, OpenContext, OpenError};
use hal::{Actuators, Hal, new_instance_id};
use node::TimingMode;
use wire::BackendKind;
use wire::iceoryx2::config::Config;
use wire::ipc::{self, IpcNode};
use wire::service::Namespace;

const Q0: [f64; 7] = [0.0, 0.26, 3.0, -2.27, 0.0, 0.96, 1.5];
const BIAS: [f64; 7] = [0.5, -1.0, 0.25, 0.0, 2.0, -0.5, 0.125];

struct CalibratedRig {
    node: IpcNode,
    robot: Namespace,
    plant: StandInPlant,
}

impl Rig for CalibratedRig {
    type Hal = CalibratedSimHal;

    /// Through the registration, as the `hal` binary opens it.
    fn open(&mut self) -> Result<CalibratedSimHal, OpenError> {
        let ctx = OpenContext {
            node: &self.node,
            robot: &self.robot,
            actuators: Actuators::gen3(),
            instance_id: new_instance_id(),
            timing: TimingMode::Lockstep,
            device_timeout: Duration::from_millis(100),
            port_wait: Duration::ZERO,
            address: None,
            gravity: None,
        };
        let options = CalibrationOptions {
            tau_bias: Some(BIAS.to_vec()),
        };
        let hal = CalibratedSim.open(&options, &ctx)?;
        self.plant.publish()?;
        Ok(hal)
    }

    fn next_applied(&mut self, timeout: Duration) -> Option<Applied> {
        self.plant.next_applied(timeout)
    }

    fn kind(&self) -> BackendKind {
        CalibratedSim.kind()
    }

    fn ipc(&self) -> (&IpcNode, &Namespace) {
        (&self.node, &self.robot)
    }
}

fn namespace(tag: &str) -> (Config, Namespace, ipc::PrefixGuard, String) {
    let pid = std::process::id();
    let prefix = format!("pliant_{tag}_{pid}_");
    let mut config = ipc::config(None).unwrap();
    ipc::set_prefix(&mut config, &prefix).unwrap();
    let guard = ipc::PrefixGuard::new(&config);
    let robot = Namespace::new(&format!("{tag}-{pid}")).unwrap();
    (config, robot, guard, prefix)
}

fn leftovers(prefix: &str) -> Vec<String> {
    fn scan(dir: &std::path::Path, prefix: &str, found: &mut Vec<String>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(prefix) {
                found.push(e.path().display().to_string());
            } else if e.path().is_dir() {
                scan(&e.path(), prefix, found);
            }
        }
    }
    let mut found = Vec::new();
    scan(std::path::Path::new("/dev/shm"), prefix, &mut found);
    scan(std::path::Path::new("/tmp/iceoryx2"), prefix, &mut found);
    found
}

fn assert_clean(config: &Config, guard: ipc::PrefixGuard, prefix: &str) {
    // SAFETY: the prefix is this test's; its nodes are dropped.
    let existed = unsafe { ipc::remove_global_segment(config) };
    assert!(existed, "the test created no node");
    drop(guard);
    let left = leftovers(prefix);
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn the_calibrated_backend_passes_the_conformance_suite() {
    let (config, robot, guard, prefix) = namespace("confcal");
    {
        let gen3 = Actuators::gen3();
        let mut rig = CalibratedRig {
            node: ipc::open_node("hal-under-test", &config).unwrap(),
            plant: StandInPlant::new(&config, &robot, &Q0, gen3.torque_constant()).unwrap(),
            robot,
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
    }
    assert_clean(&config, guard, &prefix);
}

#[test]
fn measured_torques_come_out_less_the_bias_and_a_bad_bias_is_refused() {
    let (config, robot, guard, prefix) = namespace("calbias");
    {
        let gen3 = Actuators::gen3();
        let mut rig = CalibratedRig {
            node: ipc::open_node("hal-under-test", &config).unwrap(),
            plant: StandInPlant::new(&config, &robot, &Q0, gen3.torque_constant()).unwrap(),
            robot,
        };
        let mut hal = rig.open().unwrap();
        rig.plant
            .reading_mut()
            .torque_mut()
            .copy_from_slice(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]);
        rig.plant.publish().unwrap();
        // Shaped for 7 joints, as the loop hands it to the backend.
        let mut s = wire::Sensors::new(7, BackendKind::Sim).unwrap();
        let deadline = std::time::Instant::now() + conformance::HANG_GUARD;
        // The reading with the torques set (an earlier one may come first).
        while !(hal.read_sensors(Duration::from_millis(50), &mut s).unwrap()
            && s.tau_s()[0] != -BIAS[0])
        {
            assert!(std::time::Instant::now() < deadline, "no reading");
        }
        let want: Vec<f64> = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
            .iter()
            .zip(BIAS)
            .map(|(t, b)| t - b)
            .collect();
        assert_eq!(s.tau_s(), &want[..]);

        let err = custom_hal::check_bias(7, &[0.0; 6]).unwrap_err();
        assert!(err.contains("6 values") && err.contains("(7)"), "{err}");
        let err = custom_hal::check_bias(7, &[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]).unwrap_err();
        assert!(err.contains("--tau-bias[2] = NaN"), "{err}");
        drop(hal);
        drop(rig);
    }
    assert_clean(&config, guard, &prefix);
}
