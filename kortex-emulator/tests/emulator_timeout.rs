//! The emulated Gen3's connection inactivity watchdog: a backend that sends
//! its TCP keep-alive while servoing is never stopped; a client that goes
//! silent on TCP, or whose TCP connection drops without `CloseSession`, has
//! the arm taken back (single-level servoing, position mode, brakes on).

use std::net::{IpAddr, Ipv4Addr};
use std::time::{Duration, Instant};

use hal::{Actuators, Checked};
use hal_kortex::messages::{
    ActuatorCommand, ArmState, Command, ControlMode, ControlModeInformation, Empty, Feedback,
    ServoingMode, ServoingModeInformation,
};
use hal_kortex::{KortexConfig, KortexHal, SessionSettings, TcpClient, UdpLink, rpc};
use kortex_emulator::{Emulator, EmulatorConfig, EmulatorStats};
use wire::Sensors;

use crate::common;
use common::GravityComp;

const LOOPBACK: IpAddr = IpAddr::V4(Ipv4Addr::LOCALHOST);
/// Generous bound on each call: the tests must not depend on the load.
const CALL_TIMEOUT: Duration = Duration::from_secs(2);
/// The connection inactivity timeout the tests' sessions ask for, ms.
const TIMEOUT_MS: u32 = 100;
/// Hang guard of the polling waits (not a latency bound).
const HANG_GUARD: Duration = Duration::from_secs(10);

fn emulator() -> Emulator {
    Emulator::start(EmulatorConfig::gen3_loopback()).expect("emulator starts on loopback")
}

fn settings(connection_timeout_ms: u32) -> SessionSettings {
    SessionSettings {
        connection_inactivity_timeout_ms: connection_timeout_ms,
        ..SessionSettings::default()
    }
}

/// Polls the emulator's stats every millisecond until `ok`; panics after
/// [`HANG_GUARD`].
fn stats_until(emu: &Emulator, what: &str, ok: impl Fn(&EmulatorStats) -> bool) -> EmulatorStats {
    let give_up = Instant::now() + HANG_GUARD;
    loop {
        let st = emu.stats();
        if ok(&st) {
            return st;
        }
        assert!(Instant::now() < give_up, "hang guard: never {what}: {st:?}");
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn assert_position_mode(st: &EmulatorStats) {
    assert_eq!(st.servoing_mode, Some(ServoingMode::SingleLevel), "{st:?}");
    assert!(
        st.control_modes.iter().all(|m| *m == ControlMode::Position),
        "{st:?}"
    );
}

fn active_state(fb: &Feedback) -> i32 {
    fb.base.expect("feedback has a base").active_state
}

/// A client on raw Kortex sockets: the TCP configuration session and the
/// UDP cyclic session, driving the arm in current mode with zero current
/// and each position command equal to the measured position.
struct RawClient {
    tcp: TcpClient,
    udp: UdpLink,
    cmd: Command,
    fb: Feedback,
}

impl RawClient {
    fn connect(emu: &Emulator, connection_timeout_ms: u32) -> Self {
        let s = settings(connection_timeout_ms);
        let mut tcp = TcpClient::connect(emu.tcp_addr(), CALL_TIMEOUT).unwrap();
        tcp.create_session(&s).unwrap();
        let mut udp = UdpLink::connect(emu.udp_addr()).unwrap();
        udp.create_session(&s, CALL_TIMEOUT).unwrap();
        Self {
            tcp,
            udp,
            cmd: Command::default(),
            fb: Feedback::default(),
        }
    }

    /// Low-level servoing, one holding refresh, then current mode on
    /// every actuator (the documented order).
    fn start_servoing(&mut self, n: usize) {
        let low = ServoingModeInformation {
            servoing_mode: ServoingMode::LowLevel as i32,
        };
        self.tcp
            .call(rpc::SET_SERVOING_MODE, 0, &low, &mut Empty {})
            .unwrap();
        self.udp
            .call(rpc::REFRESH_FEEDBACK, &Empty {}, &mut self.fb, CALL_TIMEOUT)
            .unwrap();
        self.refresh();
        let current = ControlModeInformation {
            control_mode: ControlMode::Current as i32,
        };
        for device in 1..=n as u8 {
            self.tcp
                .call(rpc::SET_CONTROL_MODE, device, &current, &mut Empty {})
                .unwrap();
        }
    }

    /// One refresh: zero current, positions following the latest
    /// measurement; returns the reply's arm state.
    fn refresh(&mut self) -> i32 {
        self.cmd.frame_id = self.cmd.frame_id.wrapping_add(1);
        self.cmd.actuators.clear();
        let frame_id = self.cmd.frame_id;
        self.cmd
            .actuators
            .extend(self.fb.actuators.iter().map(|a| ActuatorCommand {
                command_id: frame_id,
                position: a.position,
                ..Default::default()
            }));
        self.udp
            .call(rpc::REFRESH, &self.cmd, &mut self.fb, CALL_TIMEOUT)
            .unwrap();
        active_state(&self.fb)
    }
}

#[test]
fn keep_alives_of_the_backend_keep_it_servoing() {
    let emu = emulator();
    let mut cfg = KortexConfig {
        tcp_port: emu.tcp_addr().port(),
        udp_port: emu.udp_addr().port(),
        reply_timeout: Duration::from_millis(20),
        device_timeout: Duration::from_secs(2),
        ..KortexConfig::new(LOOPBACK)
    };
    cfg.session = settings(TIMEOUT_MS);
    let mut hal = Checked::new(KortexHal::connect(cfg, Actuators::gen3()).unwrap());
    assert!(hal.backend().keep_alive_interval() < Duration::from_millis(u64::from(TIMEOUT_MS)));
    let mut ctl = GravityComp::new(hal.identity().instance_id);
    let mut s = Sensors::new(7, hal.identity().backend).unwrap();
    let started = Instant::now();
    let mut k = 0;
    // At least five timeouts of wall time, one period per millisecond.
    while started.elapsed() < Duration::from_millis(500) {
        assert!(
            hal.read_sensors(CALL_TIMEOUT, &mut s).unwrap(),
            "no measurement at cycle {k}"
        );
        k += 1;
        let cmd = *ctl.answer(&s, k, 0.0);
        hal.write_command(&cmd, 0).unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    let st = emu.stats();
    assert_eq!(st.connection_timeouts, 0, "{st:?}");
    assert_eq!(st.connections_dropped, 0, "{st:?}");
    assert_eq!(st.servoing_mode, Some(ServoingMode::LowLevel), "{st:?}");
    assert!(
        st.control_modes.iter().all(|m| *m == ControlMode::Current),
        "{st:?}"
    );
    assert_eq!(st.sessions_open, 2, "{st:?}");
    assert!(st.active_periods >= k, "every period applied: {st:?}");
    let link = hal.backend().link_stats();
    assert!(link.keep_alives_sent > 0, "{link:?}");
    assert!(!hal.backend().is_stopped());
    hal.backend_mut().shutdown().unwrap();
    let st = emu.stats();
    assert_position_mode(&st);
    assert_eq!(st.sessions_open, 0, "{st:?}");
}

#[test]
fn a_client_silent_on_tcp_loses_the_arm_after_its_connection_timeout() {
    let emu = emulator();
    let mut c = RawClient::connect(&emu, TIMEOUT_MS);
    c.start_servoing(emu.n_joints());
    let st = emu.stats();
    assert_eq!(st.servoing_mode, Some(ServoingMode::LowLevel), "{st:?}");
    assert!(
        st.control_modes.iter().all(|m| *m == ControlMode::Current),
        "{st:?}"
    );
    assert_eq!(
        c.refresh(),
        ArmState::ServoingLowLevel as i32,
        "servoing before the timeout"
    );
    // UDP refreshes only, for at least three timeouts: the TCP session is
    // silent all along.
    let started = Instant::now();
    while started.elapsed() < Duration::from_millis(3 * u64::from(TIMEOUT_MS)) {
        c.refresh();
        std::thread::sleep(Duration::from_millis(1));
    }
    // The watchdog runs before each refresh is served: this one, at least
    // 300 ms after the last TCP request, sees the arm taken back.
    assert_eq!(c.refresh(), ArmState::ServoingReady as i32);
    let st = emu.stats();
    assert_eq!(st.connection_timeouts, 1, "{st:?}");
    assert_eq!(st.connections_dropped, 0, "{st:?}");
    assert_position_mode(&st);
    assert!(!st.faulted, "{st:?}");
    assert_eq!(st.sessions_open, 1, "the TCP session closed: {st:?}");
    assert!(st.active_periods > 0, "active before the timeout: {st:?}");
    // From then on: refreshes on the UDP session are answered, the arm
    // inactive (no period applied); the closed TCP session is refused.
    let applied = st.active_periods;
    for _ in 0..20 {
        assert_eq!(c.refresh(), ArmState::ServoingReady as i32);
    }
    let refused = emu.stats().refused;
    assert!(
        c.tcp
            .call(rpc::KEEP_ALIVE, 0, &Empty {}, &mut Empty {})
            .is_err(),
        "the closed session is refused"
    );
    let st = emu.stats();
    assert_eq!(st.active_periods, applied, "{st:?}");
    assert_eq!(st.refused, refused + 1, "{st:?}");
    assert_eq!(st.connection_timeouts, 1, "counted once: {st:?}");
}

#[test]
fn without_a_timeout_a_silent_client_keeps_the_arm() {
    let emu = emulator();
    let mut c = RawClient::connect(&emu, 0);
    c.start_servoing(emu.n_joints());
    let started = Instant::now();
    while started.elapsed() < Duration::from_millis(3 * u64::from(TIMEOUT_MS)) {
        assert_eq!(c.refresh(), ArmState::ServoingLowLevel as i32);
        std::thread::sleep(Duration::from_millis(1));
    }
    let st = emu.stats();
    assert_eq!(st.connection_timeouts, 0, "{st:?}");
    assert_eq!(st.servoing_mode, Some(ServoingMode::LowLevel), "{st:?}");
}

#[test]
fn a_dropped_tcp_connection_releases_the_arm() {
    let emu = emulator();
    // No timeout: only the dropped connection can take the arm back.
    let mut c = RawClient::connect(&emu, 0);
    c.start_servoing(emu.n_joints());
    for _ in 0..10 {
        assert_eq!(c.refresh(), ArmState::ServoingLowLevel as i32);
    }
    // Another client's connection drops: not the servoing one, the arm stays.
    let mut other = TcpClient::connect(emu.tcp_addr(), CALL_TIMEOUT).unwrap();
    other.create_session(&settings(TIMEOUT_MS)).unwrap();
    assert_eq!(emu.stats().sessions_open, 3);
    drop(other);
    let st = stats_until(&emu, "the other connection closed", |s| {
        s.connections_dropped == 1
    });
    assert_eq!(st.servoing_mode, Some(ServoingMode::LowLevel), "{st:?}");
    assert_eq!(st.sessions_open, 2, "{st:?}");
    assert_eq!(c.refresh(), ArmState::ServoingLowLevel as i32);

    // The servoing client's TCP connection drops without CloseSession.
    let RawClient { tcp, udp, cmd, fb } = c;
    drop(tcp);
    let st = stats_until(&emu, "the arm released", |s| {
        s.servoing_mode == Some(ServoingMode::SingleLevel)
    });
    assert_position_mode(&st);
    assert_eq!(st.connections_dropped, 2, "{st:?}");
    assert_eq!(st.connection_timeouts, 0, "{st:?}");
    assert_eq!(st.sessions_open, 1, "the UDP session remains: {st:?}");
    let mut c = RawClient {
        tcp: TcpClient::connect(emu.tcp_addr(), CALL_TIMEOUT).unwrap(),
        udp,
        cmd,
        fb,
    };
    let applied = st.active_periods;
    assert_eq!(c.refresh(), ArmState::ServoingReady as i32);
    assert_eq!(emu.stats().active_periods, applied, "the brakes hold it");
}
