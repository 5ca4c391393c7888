//! A HAL backend of a lab's own, as one crate: the simulated plant behind
//! the `sim` backend, with its joint-torque sensors calibrated (a per-joint
//! bias, Nm, subtracted from every measured tau_s before the controller
//! sees it). Everything else is the sim backend's, and the checks of every
//! command (instance, mode, limits, finiteness) and the counters are the
//! HAL loop's: this crate only adds what differs and registers it
//! ([`CalibratedSim`], one line in `src/main.rs`).

#![warn(missing_docs)]
#![forbid(unsafe_code)]

use core::time::Duration;

use hal::registry::{Backend, OpenContext, OpenError};
use hal::sim::SimHal;
use hal::{Actuators, DeviceError, Hal, HalIdentity, ValidCommand};
use wire::{BackendKind, MAX_JOINTS, Sensors};

/// The backend's own `hal` options.
#[derive(Debug, Clone, clap::Args)]
pub struct CalibrationOptions {
    /// calibrated-sim: joint-torque sensor bias, Nm, one per joint
    /// (comma-separated), subtracted from the measured tau_s (default 0).
    #[arg(long, value_name = "NM,..", value_delimiter = ',')]
    pub tau_bias: Option<Vec<f64>>,
}

/// The registration: `hal --backend calibrated-sim [--tau-bias NM,..]`.
#[derive(Debug, Clone, Copy, Default)]
pub struct CalibratedSim;

/// The sim backend with calibrated torque sensors.
#[derive(Debug)]
pub struct CalibratedSimHal {
    sim: SimHal,
    /// tau_s bias per joint, Nm (preallocated: read_sensors allocates nothing).
    bias: [f64; MAX_JOINTS],
}

impl CalibratedSimHal {
    /// Wraps an opened sim backend; `bias` must have one finite value per
    /// joint ([`check_bias`]).
    pub fn new(sim: SimHal, bias: &[f64]) -> Result<Self, String> {
        let n = sim.n_joints();
        check_bias(n, bias)?;
        let mut b = [0.0; MAX_JOINTS];
        b[..n].copy_from_slice(bias);
        Ok(Self { sim, bias: b })
    }
}

/// A bias of one finite torque (Nm) per joint of an `n`-joint arm; the
/// error names the field, the value and what is accepted.
pub fn check_bias(n: usize, bias: &[f64]) -> Result<(), String> {
    if bias.len() != n {
        return Err(format!(
            "--tau-bias has {} values; accepted: one per joint ({n})",
            bias.len()
        ));
    }
    match bias.iter().enumerate().find(|(_, b)| !b.is_finite()) {
        Some((j, b)) => Err(format!(
            "--tau-bias[{j}] = {b} Nm is not finite; accepted: a finite torque"
        )),
        None => Ok(()),
    }
}

impl Hal for CalibratedSimHal {
    fn identity(&self) -> HalIdentity {
        self.sim.identity()
    }
    fn actuators(&self) -> &Actuators {
        self.sim.actuators()
    }
    fn start(&mut self) -> Result<(), DeviceError> {
        self.sim.start()
    }
    fn read_sensors(&mut self, timeout: Duration, out: &mut Sensors) -> Result<bool, DeviceError> {
        let fresh = self.sim.read_sensors(timeout, out)?;
        if fresh {
            for (tau, b) in out.tau_s_mut().iter_mut().zip(&self.bias) {
                *tau -= b;
            }
        }
        Ok(fresh)
    }
    fn device_seq(&self) -> Option<u64> {
        self.sim.device_seq()
    }
    fn write_command(&mut self, command: &ValidCommand) -> Result<(), DeviceError> {
        self.sim.write_command(command)
    }
    fn hold(&mut self) -> Result<(), DeviceError> {
        self.sim.hold()
    }
    fn safe_state(&mut self) -> Result<(), DeviceError> {
        self.sim.safe_state()
    }
    fn stop(&mut self) -> Result<(), DeviceError> {
        self.sim.stop()
    }
}

impl Backend for CalibratedSim {
    type Options = CalibrationOptions;
    type Hal = CalibratedSimHal;

    fn name(&self) -> &'static str {
        "calibrated-sim"
    }

    fn about(&self) -> &'static str {
        "the simulated plant with a torque-sensor bias calibration (--tau-bias)"
    }

    fn kind(&self) -> BackendKind {
        BackendKind::Sim
    }

    fn lockstep(&self) -> bool {
        true
    }

    fn open(
        &self,
        o: &CalibrationOptions,
        ctx: &OpenContext<'_>,
    ) -> Result<CalibratedSimHal, OpenError> {
        let n = ctx.actuators.n_joints();
        let bias = o.tau_bias.clone().unwrap_or_else(|| vec![0.0; n]);
        // Validated before any port is taken.
        check_bias(n, &bias)?;
        let sim = SimHal::waiting_for_port(
            ctx.node,
            ctx.robot,
            ctx.actuators.clone(),
            ctx.instance_id,
            ctx.port_wait,
        )?;
        Ok(CalibratedSimHal::new(sim, &bias)?)
    }
}
