//! `controller`: the compliant controller as its own process. A thin loop
//! that moves samples between iceoryx2 ports and a
//! [`controller::node::ControlNode`] (state machine and law, IPC-free):
//! one [`Torques`] answering each new [`Sensors`] sample, one [`Status`] per
//! command, setpoints taken without blocking once per cycle.
//!
//! Waiting for sensors, real time (spin-then-block, `--spin-us` S > 0): the
//! HAL ticks on an absolute grid, so the next sample's publish time is
//! known to within the HAL's wake-up latency. The loop learns the grid
//! from the samples' stamps ([`TickGrid`]), sleeps on the event until S/2
//! before the next expected sample (a precise timeout; an early sample
//! wakes it) and polls the queue from shared memory, yielding the CPU
//! between polls, until S/2 after it; a sample outside that window is
//! waited for on the event as before, so a wrong estimate costs only the
//! spin. Why: the event wake-up path (a context switch through the
//! event socket and several listener calls, or a wake-up across CPUs at
//! about 30 µs on the reference VM) cost more than the whole control law.
//! After sending a command the loop yields once, so that a HAL spinning for
//! it on the same CPU takes it before the status is written. Lockstep keeps
//! the plain event wait (its samples follow no clock).
//!
//! Exit codes: 0 clean stop (SIGINT/SIGTERM), 1 start-up or configuration
//! error (including a second controller for the same robot), 3 runtime
//! fault (the law produced a non-finite command, or iceoryx2 failed).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::{Parser, ValueEnum};
use controller::node::{ControlNode, Cycle, NodeFault, NodeStats};
use controller::{Controller, ControllerConfig, MatrixSpec};
use hal::ipc::{IpcNode, Receiver, RecvError, Sender};
use hal::monotonic_ns;
use hal::runtime::{CommonArgs, TimingMode};
use hal::service::{self, Buffer};
use hal::wire::{Sensors, Setpoint, Status, Torques};
use model::Model;

/// Pliant's compliant controller process: reads the HAL's sensor samples,
/// runs the joint- or task-space law with the friction observer, and answers
/// every sample with a joint torque command.
#[derive(Debug, Parser)]
#[command(name = "controller", version)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
    /// Robot description (URDF); the embedded Kinova Gen3 when omitted. A
    /// non-Gen3 robot needs a --config with gains of its size.
    #[arg(long, value_name = "FILE")]
    urdf: Option<PathBuf>,
    /// Friction observer (eq. 6): `off` sets K_l = 0, so f = 0 and the law is
    /// the plain compliance controller.
    #[arg(long, value_enum, default_value_t = Switch::On, value_name = "ON|OFF")]
    friction_observer: Switch,
    /// Sensors count as lost after this many control periods (dt of the
    /// configuration) without a new sample; the controller then stops
    /// commanding until sensors return. 1..=1000000.
    #[arg(long, default_value_t = 50, value_name = "PERIODS")]
    sensor_timeout: u32,
    /// Print the effective configuration (defaults merged with --config and
    /// the switches above) as TOML and exit.
    #[arg(long)]
    print_config: bool,
}

/// An on/off switch on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Switch {
    On,
    Off,
}

/// The ports of the controller process, created on the loop's thread.
struct Ports {
    torques: Sender<Torques>,
    status: Sender<Status>,
    sensors: Receiver<Sensors>,
    setpoint: Receiver<Setpoint>,
}

/// Why the loop ended.
enum Stop {
    /// SIGINT or SIGTERM.
    Signal,
    /// The law failed.
    Fault(NodeFault),
    /// iceoryx2 failed (receive or send).
    Ipc(anyhow::Error),
}

/// Counts the loop keeps besides the node's.
#[derive(Default)]
struct LoopStats {
    malformed_sensors: u64,
    malformed_setpoints: u64,
}

/// Longest single wait while no sensor deadline is near: bounds how late a
/// termination request or a lost stream is seen.
const MAX_WAIT: Duration = Duration::from_millis(10);

fn effective_config(cli: &Cli) -> anyhow::Result<ControllerConfig> {
    let mut config = ControllerConfig::gen3_default();
    if let Some(path) = &cli.common.config {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("--config {}: cannot read the file", path.display()))?;
        config = config
            .merged_with_toml(&text)
            .with_context(|| format!("--config {}", path.display()))?;
    }
    if cli.friction_observer == Switch::Off {
        config.gains.kl = MatrixSpec::Scalar(0.0);
    }
    Ok(config)
}

fn load_model(cli: &Cli) -> anyhow::Result<Model> {
    match &cli.urdf {
        None => Ok(Model::gen3()),
        Some(path) => {
            Model::from_urdf_file(path).with_context(|| format!("--urdf {}", path.display()))
        }
    }
}

fn open_ports(node: &IpcNode, robot: &service::RobotName) -> anyhow::Result<Ports> {
    // Torques first: a second controller for this robot is refused here
    // (one publisher), before it subscribes to anything.
    let torques = Sender::create(node, &service::torques(robot))?;
    let status = Sender::create(node, &service::status(robot))?;
    let sensors = Receiver::create(node, &service::sensors(robot), Buffer::Latest)?;
    let setpoint = Receiver::create(node, &service::setpoint(robot), Buffer::Latest)?;
    Ok(Ports {
        torques,
        status,
        sensors,
        setpoint,
    })
}

/// Shortest wait on an event. iceoryx2 0.10 turns a wait below 1 us into a
/// socket timeout of zero, which blocks forever; this keeps every wait well
/// above that.
const MIN_WAIT: Duration = Duration::from_micros(100);

/// The newest sensor sample: take what is queued, otherwise wait once on the
/// event (at most `wait`, with a timeout that ends on time:
/// [`Receiver::wait_event`]) and take again. Events are drained before
/// samples are taken, so no wake-up is lost. `wait` zero (--busy-poll)
/// only looks: nothing sleeps on the event then, so it is not drained,
/// which spares the spin a system call per look and the HAL one per send.
fn next_sensors(rx: &Receiver<Sensors>, wait: Duration) -> Result<Option<Sensors>, RecvError> {
    if wait.is_zero() {
        return rx.take_latest();
    }
    rx.drain_events()?;
    if let Some(s) = rx.take_latest()? {
        return Ok(Some(s));
    }
    rx.wait_event(wait.max(MIN_WAIT))?;
    rx.take_latest()
}

/// The HAL's real-time tick grid as seen in the sensor stamps: the stamps
/// of one HAL instance are `T0 + k·period + latency_k` with latency ≥ 0, so
/// the grid phase is the earliest stamp seen (modulo the period). A stamp
/// earlier than the grid moves it there at once; the grid moves later by
/// the smallest latency of each [`TickGrid::BLOCK`] samples (so a stall
/// that passed for an early sample is forgotten). Integer arithmetic, no
/// allocation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct TickGrid {
    /// (HAL instance, period ns) the phase belongs to.
    source: (u64, u64),
    /// The grid point (CLOCK_MONOTONIC, ns) the last sample belongs to;
    /// None before the first sample or without a period.
    last_tick_ns: Option<u64>,
    /// Smallest latency (ns) of the samples of the current block.
    block_min_ns: u64,
    /// Samples in the current block.
    block_len: u32,
}

impl TickGrid {
    /// Learns from a sample published at `stamp_ns` by HAL `instance`
    /// ticking every `period_ns` (0: no grid).
    fn on_sample(&mut self, stamp_ns: u64, period_ns: u64, instance: u64) {
        if period_ns == 0 {
            *self = Self::default();
            return;
        }
        let last = match self.last_tick_ns {
            Some(t) if self.source == (instance, period_ns) => t,
            // A new HAL (hot swap) or period: a new grid.
            _ => {
                *self = Self {
                    source: (instance, period_ns),
                    last_tick_ns: Some(stamp_ns),
                    ..Self::default()
                };
                return;
            }
        };
        // Offset of this stamp from the grid, in (-period/2, period/2].
        let p = i128::from(period_ns);
        let mut offset = (i128::from(stamp_ns) - i128::from(last)).rem_euclid(p);
        if offset > p / 2 {
            offset -= p;
        }
        // Earlier than the grid: the grid was learnt from late samples and
        // moves to this one; later: this sample's latency.
        if offset <= 0 {
            self.last_tick_ns = Some(stamp_ns);
            self.block_len = 0;
            return;
        }
        let latency = offset as u64;
        self.block_min_ns = if self.block_len == 0 {
            latency
        } else {
            self.block_min_ns.min(latency)
        };
        self.block_len += 1;
        let mut tick = stamp_ns - latency;
        if self.block_len >= Self::BLOCK {
            tick += self.block_min_ns;
            self.block_len = 0;
        }
        self.last_tick_ns = Some(tick);
    }

    /// Samples after which the grid follows their smallest latency.
    const BLOCK: u32 = 256;

    /// The poll window `(from, until)` (ns) around the next expected
    /// sample, `spin_ns` long, or None without a grid.
    fn window(&self, spin_ns: u64) -> Option<(u64, u64)> {
        let next = self.last_tick_ns? + self.source.1;
        Some((next.saturating_sub(spin_ns / 2), next + spin_ns / 2))
    }
}

/// Waits left to the sleep before a poll window: shorter than this, the
/// loop polls at once rather than arm a timer.
const MIN_SLEEP_NS: u64 = 20_000;

/// The spin of spin-then-block: takes a queued sample at once; otherwise
/// sleeps on the event until `from_ns` (precisely, and woken by a sample
/// that comes early) and from then polls the queue until `until_ns`,
/// yielding the CPU between polls. Returns None when no sample came by
/// `until_ns`; a signal only shortens the sleep (the loop sees it).
fn spin_sensors(
    rx: &Receiver<Sensors>,
    from_ns: u64,
    until_ns: u64,
) -> Result<Option<Sensors>, RecvError> {
    // Notifications of samples taken earlier: drained first, so that the
    // sleep below waits for a new one (ordering rule: drain, take, sleep).
    rx.drain_events()?;
    loop {
        if let Some(s) = rx.take_latest()? {
            return Ok(Some(s));
        }
        let now = monotonic_ns();
        if now >= until_ns {
            return Ok(None);
        }
        if from_ns >= now + MIN_SLEEP_NS {
            match rx.wait_event(Duration::from_nanos(from_ns - now)) {
                Ok(_) | Err(RecvError::Wait { .. }) => {}
                Err(e) => return Err(e),
            }
        } else {
            std::thread::yield_now();
        }
    }
}

/// True once SIGINT or SIGTERM arrived (iceoryx2's handlers record them).
fn termination_requested(node: &IpcNode) -> bool {
    node.wait(Duration::ZERO).is_err()
}

/// Takes the newest setpoint, if one arrived, into the node.
fn take_setpoint(ports: &Ports, cn: &mut ControlNode, ls: &mut LoopStats) -> Result<(), Stop> {
    match ports.setpoint.take_latest() {
        Ok(Some(sp)) => {
            cn.on_setpoint(&sp);
            // Its wake-up event is not waited on: drain it so the listener
            // never fills.
            drain(&ports.setpoint)
        }
        Ok(None) => Ok(()),
        Err(RecvError::Malformed { source, .. }) => {
            ls.malformed_setpoints += 1;
            cn.on_malformed_setpoint(source);
            Ok(())
        }
        Err(e) => Err(Stop::Ipc(e.into())),
    }
}

fn drain<T: hal::wire::WireSample>(rx: &Receiver<T>) -> Result<(), Stop> {
    match rx.drain_events() {
        Ok(_) | Err(RecvError::Wait { .. }) => Ok(()),
        Err(e) => Err(Stop::Ipc(e.into())),
    }
}

/// Publishes the command (if `command`) and the status. With `yield_cpu`
/// the CPU is offered between the two: a HAL spinning for the command on
/// this CPU takes it before the status is written (see `--spin-us`).
fn publish(ports: &Ports, cn: &ControlNode, command: bool, yield_cpu: bool) -> Result<(), Stop> {
    if command {
        ports
            .torques
            .send(cn.torques())
            .map_err(|e| Stop::Ipc(e.into()))?;
        if yield_cpu {
            std::thread::yield_now();
        }
    }
    ports
        .status
        .send(cn.status())
        .map_err(|e| Stop::Ipc(e.into()))?;
    Ok(())
}

/// How the loop waits for sensors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct WaitPlan {
    /// Spin on the queue (--busy-poll).
    busy_poll: bool,
    /// Spin-then-block budget per period, ns (0: off; forced 0 with
    /// busy_poll).
    spin_ns: u64,
    /// Real time: poll around the expected sample (see the module docs).
    realtime: bool,
}

impl WaitPlan {
    fn new(busy_poll: bool, spin_us: u64, timing: TimingMode) -> Self {
        Self {
            busy_poll,
            spin_ns: if busy_poll { 0 } else { spin_us * 1_000 },
            realtime: timing == TimingMode::Realtime,
        }
    }
}

/// The loop: wait for sensors (on the event, polling around the expected
/// sample in real time, or spinning with --busy-poll), answer each new
/// sample, detect a lost stream, stop on a signal. The per-cycle path
/// allocates nothing beyond iceoryx2's own work per send.
fn control_loop(
    node: &IpcNode,
    ports: &Ports,
    cn: &mut ControlNode,
    plan: WaitPlan,
    ls: &mut LoopStats,
) -> Stop {
    let WaitPlan {
        busy_poll, spin_ns, ..
    } = plan;
    let mut grid = TickGrid::default();
    loop {
        if termination_requested(node) {
            return Stop::Signal;
        }
        let window = match grid.window(spin_ns) {
            Some((from, until)) if plan.realtime && spin_ns > 0 && monotonic_ns() < until => {
                Some((from, until))
            }
            _ => None,
        };
        let wait = if busy_poll {
            Duration::ZERO
        } else {
            match cn.sensor_deadline_ns() {
                // Wake just after the deadline so the loss is seen on time.
                Some(d) => (Duration::from_nanos(d.saturating_sub(monotonic_ns())) + MIN_WAIT)
                    .min(MAX_WAIT),
                None => MAX_WAIT,
            }
        };
        let got = match window {
            Some((from, until)) => spin_sensors(&ports.sensors, from, until),
            None => next_sensors(&ports.sensors, wait),
        };
        let sample = match got {
            Ok(s) => s,
            // Interrupted by a signal: the check at the top decides.
            Err(RecvError::Wait { .. }) => continue,
            Err(RecvError::Malformed { .. }) => {
                ls.malformed_sensors += 1;
                None
            }
            Err(e) => return Stop::Ipc(e.into()),
        };
        if let Err(stop) = take_setpoint(ports, cn, ls) {
            return stop;
        }
        if let Some(s) = &sample {
            grid.on_sample(s.stamp_ns, s.period_ns, s.hal_instance_id);
        }
        let commanded = match sample {
            Some(s) => match cn.on_sensors(&s, monotonic_ns()) {
                Ok(Cycle::Command) => true,
                Ok(Cycle::Ignored(_)) => false,
                Err(fault) => {
                    // Tell tools why the commands stopped, then exit.
                    let _ = publish(ports, cn, false, false);
                    return Stop::Fault(fault);
                }
            },
            None => false,
        };
        let result = if commanded {
            publish(ports, cn, true, spin_ns > 0)
        } else {
            // Samples that are all ignored (a retired HAL) must not hide a
            // lost stream: check the deadline whenever nothing was answered.
            match drain(&ports.setpoint) {
                Ok(()) if cn.on_idle(monotonic_ns()) => publish(ports, cn, false, false),
                other => other,
            }
        };
        if let Err(stop) = result {
            return stop;
        }
    }
}

fn summary(stats: &NodeStats, ls: &LoopStats, cn: &ControlNode) -> String {
    let mean_us = if stats.commands > 0 {
        stats.compute_ns_sum as f64 / stats.commands as f64 / 1e3
    } else {
        0.0
    };
    let mut s = format!(
        "{} commands, {} starts, {} HAL switches, {} sensor losses; setpoints {} accepted, {} rejected ({} malformed); \
         step time mean {:.1} us, max {:.1} us; sensor samples ignored: {} stale, {} from retired HALs, {} device lost, {} invalid, {} malformed",
        stats.commands,
        stats.starts,
        stats.hal_switches,
        stats.sensor_losses,
        stats.setpoints_accepted,
        stats.setpoints_rejected,
        ls.malformed_setpoints,
        mean_us,
        stats.compute_ns_max as f64 / 1e3,
        stats.stale_sensors,
        stats.retired_sensors,
        stats.device_lost_sensors,
        stats.invalid_sensors,
        ls.malformed_sensors,
    );
    if let Some(r) = cn.last_rejection() {
        s.push_str(&format!("; last rejected setpoint: {r}"));
    }
    s
}

fn run(cli: &Cli) -> anyhow::Result<ExitCode> {
    let robot = cli.common.robot_name()?;
    let config = effective_config(cli)?;
    if cli.print_config {
        print!("{}", config.to_toml_string()?);
        return Ok(ExitCode::SUCCESS);
    }
    let model = load_model(cli)?;
    let ctl = Controller::new(&config, model).context("controller configuration")?;
    let mut cn = ControlNode::new(ctl, cli.sensor_timeout).context("--sensor-timeout")?;
    let node = cli.common.open_node("controller")?;
    let ports = open_ports(&node, &robot)?;
    cli.common.apply_realtime()?;

    let ctl = cn.controller();
    let frame = &ctl.model().frames()[ctl.params().frame.0].name;
    hal::log_line!(
        "controller: robot {robot} ({} joints, task frame {frame}), timing {}{}, dt {} ms, friction observer {}, \
         sensor timeout {} periods ({} ms); waiting for sensors on {}",
        ctl.model().nq(),
        cli.common.timing.as_str(),
        if cli.common.busy_poll {
            " (busy-poll)"
        } else {
            ""
        },
        ctl.params().dt * 1e3,
        if cli.friction_observer == Switch::On {
            "on"
        } else {
            "off"
        },
        cli.sensor_timeout,
        cn.sensor_timeout_ns() as f64 / 1e6,
        ports.sensors.service_name(),
    );

    let mut ls = LoopStats::default();
    let plan = WaitPlan::new(cli.common.busy_poll, cli.common.spin_us, cli.common.timing);
    let stop = control_loop(&node, &ports, &mut cn, plan, &mut ls);
    let text = summary(cn.stats(), &ls, &cn);
    // Ports before the node: release the torque service cleanly.
    drop(ports);
    drop(node);
    Ok(match stop {
        Stop::Signal => {
            hal::log_line!("controller: stopped on request: {text}");
            ExitCode::SUCCESS
        }
        Stop::Fault(fault) => {
            hal::log_line!("controller: stopped by a fault: {fault}; {text}");
            ExitCode::from(3)
        }
        Stop::Ipc(e) => {
            hal::log_line!("controller: stopped by an iceoryx2 failure: {e:#}; {text}");
            ExitCode::from(3)
        }
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(&cli) {
        Ok(code) => code,
        Err(e) => {
            hal::log_line!("controller: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[global_allocator]
    static GLOBAL: alloc_count::Counting = alloc_count::Counting;

    const P: u64 = 1_000_000;

    #[test]
    fn tick_grid_learns_the_earliest_phase_and_predicts_the_next_tick() {
        let mut g = TickGrid::default();
        assert_eq!(g.window(50_000), None, "no grid before a sample");
        // HAL grid at 10 ms + k ms; latencies 30, 12, 40 µs, one period
        // skipped (an overrun) between the second and the third.
        g.on_sample(10 * P + 30_000, P, 7);
        assert_eq!(g.window(50_000), Some((11 * P + 5_000, 11 * P + 55_000)));
        g.on_sample(11 * P + 12_000, P, 7);
        // Earlier than the learnt grid: the grid moves to it.
        assert_eq!(g.window(50_000), Some((12 * P - 13_000, 12 * P + 37_000)));
        g.on_sample(13 * P + 40_000, P, 7);
        // Later: latency, the grid stays (modulo the period).
        assert_eq!(g.window(50_000), Some((14 * P - 13_000, 14 * P + 37_000)));
        // A new HAL instance: a new grid from its first sample.
        g.on_sample(14 * P + 500_000, P, 8);
        assert_eq!(g.window(0), Some((15 * P + 500_000, 15 * P + 500_000)));
        // No period (not ticking): no grid.
        g.on_sample(16 * P, 0, 8);
        assert_eq!(g.window(50_000), None);
    }

    #[test]
    fn tick_grid_recovers_from_a_stall_taken_for_an_early_sample() {
        let mut g = TickGrid::default();
        g.on_sample(P + 10_000, P, 1);
        // A 960 µs stall looks like a sample 30 µs before the next tick.
        g.on_sample(2 * P + 970_000, P, 1);
        assert_eq!(g.window(0), Some((3 * P + 970_000, 3 * P + 970_000)));
        // The next samples show 30..40 µs of latency on that wrong grid;
        // after one block the grid follows their smallest latency.
        for k in 0..TickGrid::BLOCK as u64 {
            g.on_sample((4 + k) * P + 10_000 + (k % 10) * 1_000, P, 1);
        }
        let last = 3 + TickGrid::BLOCK as u64;
        assert_eq!(
            g.window(0),
            Some(((last + 1) * P + 10_000, (last + 1) * P + 10_000))
        );
    }

    #[test]
    fn tick_grid_offsets_wrap_to_the_nearest_tick() {
        let mut g = TickGrid::default();
        g.on_sample(5 * P + 20_000, P, 1);
        // 0.9 periods later than the grid is 0.1 periods before the next
        // tick: the grid moves earlier, it does not count 900 µs latency.
        g.on_sample(6 * P + 920_000 - P, P, 1);
        let (from, until) = g.window(10_000).unwrap();
        assert_eq!((from, until), (6 * P + 915_000, 6 * P + 925_000));
    }

    #[test]
    fn wait_plan_spins_only_without_busy_poll_and_polls_only_in_real_time() {
        let p = WaitPlan::new(false, 50, TimingMode::Realtime);
        assert_eq!((p.spin_ns, p.realtime), (50_000, true));
        assert_eq!(WaitPlan::new(true, 50, TimingMode::Realtime).spin_ns, 0);
        assert!(!WaitPlan::new(false, 50, TimingMode::Lockstep).realtime);
        let cli = Cli::parse_from(["controller"]);
        assert_eq!(cli.common.spin_us, hal::runtime::DEFAULT_SPIN_US);
        assert!(Cli::try_parse_from(["controller", "--spin-us", "1001"]).is_err());
    }

    /// The spin path (take, sleep to the window, poll with yields) allocates
    /// nothing, finds a queued sample at once, and gives up at the window's
    /// end without one.
    #[test]
    fn spin_sensors_takes_or_times_out_without_allocating() {
        let pid = std::process::id();
        let prefix = format!("pliant_ctlspin_{pid}_");
        let mut config = hal::ipc::config(None).unwrap();
        hal::ipc::set_prefix(&mut config, &prefix).unwrap();
        let robot = service::RobotName::new(&format!("ctlspin-{pid}")).unwrap();
        {
            let node = hal::ipc::open_node_with(
                "spin",
                &config,
                hal::iceoryx2::prelude::SignalHandlingMode::Disabled,
            )
            .unwrap();
            let tx = Sender::create(&node, &service::sensors(&robot)).unwrap();
            let rx = Receiver::create(&node, &service::sensors(&robot), Buffer::Latest).unwrap();
            let mut s = Sensors::new(7, hal::wire::BackendKind::Sim).unwrap();
            let mut allocations = 0;
            for k in 1..=200u64 {
                s.seq = k;
                tx.send(&s).unwrap();
                let now = monotonic_ns();
                let (n, got) = alloc_count::count(|| spin_sensors(&rx, now + P, now + 2 * P));
                assert_eq!(got.unwrap().map(|g| g.seq), Some(k), "queued sample {k}");
                // Nothing queued: sleep 30 µs, poll 30 µs, give up.
                let now = monotonic_ns();
                let (m, none) =
                    alloc_count::count(|| spin_sensors(&rx, now + 30_000, now + 60_000));
                assert!(none.unwrap().is_none());
                assert!(
                    monotonic_ns() >= now + 60_000,
                    "gave up before the window's end"
                );
                if k > 10 {
                    allocations += n + m;
                }
            }
            assert_eq!(allocations, 0, "the spin path allocated");
        }
        // SAFETY: the prefix is this test's own and its node is dropped.
        unsafe { hal::ipc::remove_global_segment(&config) };
    }

    #[test]
    fn cli_definition_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn friction_observer_off_zeroes_kl_only() {
        let cli = Cli::parse_from(["controller", "--friction-observer", "off"]);
        let c = effective_config(&cli).unwrap();
        let d = ControllerConfig::gen3_default();
        assert_eq!(c.gains.kl, MatrixSpec::Scalar(0.0));
        assert_eq!(c.gains.klp, d.gains.klp);
        assert_eq!(c.gains.kp, d.gains.kp);
        let on = effective_config(&Cli::parse_from(["controller"])).unwrap();
        assert_eq!(on, d);
    }
}
