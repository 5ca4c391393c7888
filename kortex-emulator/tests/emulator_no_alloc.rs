//! The `kortex` backend's per-period path, behind the HAL loop's checks,
//! allocates nothing: read the feedback datagram, convert it, check the
//! command, build and send the next refresh (a command, a hold, a dropped
//! reply's re-send, a TCP keep-alive), against the emulator over
//! loopback. Counted by a global allocator on the test thread only (the
//! emulator's threads allocate freely), after a warm-up.

use std::net::{IpAddr, Ipv4Addr};
use std::time::Duration;

use hal::{Actuators, Checked};
use hal_kortex::{KortexConfig, KortexHal};
use kortex_emulator::{Emulator, EmulatorConfig, Faults};
use wire::{ControlMode, Sensors, Torques};

#[test]
fn kortex_cycle_allocates_nothing() {
    let emu = Emulator::start(EmulatorConfig {
        faults: Faults {
            drop_every: Some(9),
            corrupt_every: Some(13),
            late_every: Some(17),
            ..Faults::default()
        },
        ..EmulatorConfig::gen3_loopback()
    })
    .unwrap();
    let cfg = KortexConfig {
        tcp_port: emu.tcp_addr().port(),
        udp_port: emu.udp_addr().port(),
        reply_timeout: Duration::from_millis(10),
        device_timeout: Duration::from_secs(2),
        ..KortexConfig::new(IpAddr::V4(Ipv4Addr::LOCALHOST))
    };
    // A keep-alive on TCP at every refresh (interval 1 ms, each period takes
    // longer), so its path is counted too.
    let mut cfg = cfg;
    cfg.session.connection_inactivity_timeout_ms = 4;
    let mut hal = Checked::new(KortexHal::connect(cfg, Actuators::gen3()).unwrap());
    let mut s = Sensors::new(7, hal.identity().backend).unwrap();
    let mut cmd = Torques::new(7, ControlMode::Joint).unwrap();
    cmd.hal_instance_id = hal.identity().instance_id;
    let mut cycle = |hal: &mut Checked<KortexHal>, k: u64| {
        assert!(hal.read_sensors(Duration::from_secs(2), &mut s).unwrap());
        if k % 10 == 3 {
            hal.hold().unwrap();
        } else {
            // Small torques: the arm sags slowly under gravity; no matter here.
            cmd.tau_c_mut()[6] = 0.001 * (k % 7) as f64;
            cmd.sensor_seq = k;
            hal.write_command(&cmd, 0).unwrap();
        }
    };
    for k in 0..100 {
        cycle(&mut hal, k);
    }
    let (n, ()) = alloc_count::count(|| {
        for k in 100..400 {
            cycle(&mut hal, k);
        }
    });
    let link = hal.backend().link_stats();
    assert!(
        link.replies_dropped > 20 && link.malformed > 10 && link.replies_late > 5,
        "the faulty paths ran: {link:?}"
    );
    assert!(link.keep_alives_sent > 10, "keep-alives ran: {link:?}");
    assert_eq!(n, 0, "allocations in 300 periods");
}
