//! The `franka` backend's period allocates nothing: read the state, g(q),
//! answer it (and a hold), counted by a global allocator on this thread
//! over 500 periods of a running motion, after the motion has started.

use std::time::Duration;

use hal::{Checked, new_instance_id};
use hal_franka::Version;
use wire::Sensors;

use crate::common;

#[test]
fn the_franka_period_allocates_nothing() {
    let emu = common::emulator(Version::V10);
    let mut hal = Checked::new(common::open(&emu, new_instance_id()).unwrap());
    hal.start().unwrap();
    let id = hal.identity().instance_id;
    let mut g = common::gravity();
    let mut s = Sensors::default();
    let mut tau = [0.0; 7];
    let mut period = |hal: &mut Checked<_>, k: usize| {
        while !hal.read_sensors(Duration::from_millis(20), &mut s).unwrap() {}
        g.gravity(s.q_s(), &mut tau);
        if k % 10 == 9 {
            hal.hold().unwrap();
        } else {
            let cmd = hal::conformance::command(id, s.seq, &tau);
            hal.write_command(&cmd, 1).unwrap();
        }
    };
    // Warm-up: the motion starts (a TCP call) in the first write.
    for k in 0..50 {
        period(&mut hal, k);
    }
    let (n, ()) = alloc_count::count(|| {
        for k in 0..500 {
            period(&mut hal, k);
        }
    });
    assert_eq!(n, 0, "{n} allocations in 500 periods");
    let link = hal.backend().link_stats();
    assert!(link.commands >= 450, "{link:?}");
    hal.stop().unwrap();
}
