//! The conformance suite ([`hal::conformance`]) against the `sim` backend,
//! with a stand-in plant answering over real iceoryx2 services; and against
//! deliberately broken wrappers of it, one per backend rule, to show that
//! each check fails when the contract is broken. The rejection rules are
//! the loop's, not a backend's (a backend never sees a bad command, so none
//! can clamp one): their check runs here on the sim backend, and the
//! rejections themselves are tested once in `hal/src/runner/checked.rs`.

use std::any::Any;
use std::cell::RefCell;
use std::time::Duration;

use hal::conformance::{self, Applied, Rig, StandInPlant};
use hal::registry::OpenError;
use hal::sim::SimHal;
use hal::{Actuators, DeviceError, Hal, HalIdentity, ValidCommand};
use test_support::TestNamespace as TestEnv;
use wire::ipc::{self, IpcNode};
use wire::service::Namespace;
use wire::{BackendKind, Sensors};

const Q0: [f64; 7] = [0.0, 0.26, 3.0, -2.27, 0.0, 0.96, 1.5];

struct SimRig {
    env: TestEnv,
    robot: Namespace,
    node: IpcNode,
    plant: StandInPlant,
    defect: Option<Defect>,
}

impl SimRig {
    fn new(env: TestEnv, defect: Option<Defect>) -> Self {
        let node = ipc::open_node("hal-under-test", &env.config).unwrap();
        let gen3 = Actuators::gen3();
        let robot = env.namespace();
        let plant = StandInPlant::new(&env.config, &robot, &Q0, gen3.torque_constant()).unwrap();
        Self {
            env,
            robot,
            node,
            plant,
            defect,
        }
    }
}

impl Rig for SimRig {
    type Hal = Mutant;

    fn open(&mut self) -> Result<Mutant, OpenError> {
        let hal = SimHal::new(&self.node, &self.robot, Actuators::gen3())?;
        // Measurements keep no history: a new HAL gets the next one.
        self.plant.publish()?;
        Ok(Mutant {
            inner: Some(hal),
            defect: self.defect,
        })
    }

    fn next_applied(&mut self, timeout: Duration) -> Option<Applied> {
        self.plant.next_applied(timeout)
    }

    fn kind(&self) -> BackendKind {
        BackendKind::Sim
    }

    fn ipc(&self) -> (&IpcNode, &Namespace) {
        (&self.node, &self.robot)
    }
}

/// One way to break the contract.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Defect {
    /// Stamps the wrong backend kind.
    WrongKind,
    /// Drives the previous command instead of the new one (its command
    /// buffer is never updated: every write is a hold).
    IgnoresCommand,
    /// Holds by braking.
    HoldBrakes,
    /// "Safe state" that holds the previous current.
    SafeHolds,
    /// Stop that sends one more period.
    StopDrives,
    /// Never lets its device port go (leaked on drop).
    Leaks,
}

thread_local! {
    /// Backends of the `Leaks` defect, dropped at the end of the test.
    static LEAKED: RefCell<Vec<Box<dyn Any>>> = const { RefCell::new(Vec::new()) };
}

/// The sim backend, optionally broken.
struct Mutant {
    inner: Option<SimHal>,
    defect: Option<Defect>,
}

impl Mutant {
    fn h(&self) -> &SimHal {
        self.inner.as_ref().unwrap()
    }
    fn m(&mut self) -> &mut SimHal {
        self.inner.as_mut().unwrap()
    }
}

impl Drop for Mutant {
    fn drop(&mut self) {
        if self.defect == Some(Defect::Leaks)
            && let Some(h) = self.inner.take()
        {
            LEAKED.with(|l| l.borrow_mut().push(Box::new(h)));
        }
    }
}

impl Hal for Mutant {
    fn identity(&self) -> HalIdentity {
        let mut id = self.h().identity();
        if self.defect == Some(Defect::WrongKind) {
            id.backend = BackendKind::Real;
        }
        id
    }
    fn actuators(&self) -> &Actuators {
        self.h().actuators()
    }
    fn read_sensors(&mut self, timeout: Duration, out: &mut Sensors) -> Result<bool, DeviceError> {
        self.m().read_sensors(timeout, out)
    }
    fn device_seq(&self) -> Option<u64> {
        self.h().device_seq()
    }
    fn write_command(&mut self, command: &ValidCommand) -> Result<(), DeviceError> {
        if self.defect == Some(Defect::IgnoresCommand) {
            return self.m().hold();
        }
        self.m().write_command(command)
    }
    fn hold(&mut self) -> Result<(), DeviceError> {
        if self.defect == Some(Defect::HoldBrakes) {
            return self.m().safe_state();
        }
        self.m().hold()
    }
    fn safe_state(&mut self) -> Result<(), DeviceError> {
        if self.defect == Some(Defect::SafeHolds) {
            return self.m().hold();
        }
        self.m().safe_state()
    }
    fn stop(&mut self) -> Result<(), DeviceError> {
        if self.defect == Some(Defect::StopDrives) {
            self.m().hold()?;
        }
        self.m().stop()
    }
}

#[test]
fn the_sim_backend_passes_the_conformance_suite() {
    let env = TestEnv::new("conf_sim");
    let prefix_check = {
        let mut rig = SimRig::new(env, None);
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
        assert_eq!(conformance::checks::<SimRig>().len(), 7);
        let SimRig { env, .. } = rig;
        env
    };
    prefix_check.assert_used_and_clean();
}

#[test]
fn each_check_fails_on_a_backend_that_breaks_its_rule() {
    let cases = [
        (Defect::WrongKind, "identity"),
        (Defect::IgnoresCommand, "read_write"),
        (Defect::HoldBrakes, "hold"),
        (Defect::SafeHolds, "safe_state"),
        (Defect::StopDrives, "stop"),
        (Defect::Leaks, "ownership"),
    ];
    for (i, (defect, check)) in cases.into_iter().enumerate() {
        let env = TestEnv::new(&format!("conf_mut{i}"));
        let env = {
            let mut rig = SimRig::new(env, Some(defect));
            let (_, f) = conformance::checks::<SimRig>()
                .into_iter()
                .find(|(n, _)| *n == check)
                .unwrap();
            let outcome = f(&mut rig);
            println!("{defect:?} -> {check}: {outcome:?}");
            assert!(
                outcome.is_err(),
                "check {check} passed a backend with defect {defect:?}"
            );
            LEAKED.with(|l| l.borrow_mut().clear());
            let SimRig { env, .. } = rig;
            env
        };
        env.assert_used_and_clean();
    }
}
