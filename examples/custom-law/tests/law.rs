//! The example law on its own: it holds after a start, pulls towards a
//! joint target, refuses what it does not take without changing its
//! target, and its step and accepted setpoints allocate nothing (a counting
//! global allocator, this test binary only) also inside a [`ControlNode`].

use controller::{ControllerConfig, Law, Reading, Setpoint, SetpointError};
use controller_node::{ControlNode, Cycle};
use custom_law::PdGravity;
use model::math::{JointVector, UnitQuaternion, Vector3};
use model::{Data, Model, gravity};
use wire::{BackendKind, Sensors};

const Q0: [f64; 7] = [0.0, 0.26, 0.5, -2.27, 0.0, 0.96, 1.57];
const ZERO: [f64; 7] = [0.0; 7];

fn law() -> PdGravity {
    PdGravity::new(&ControllerConfig::gen3_default(), Model::gen3()).unwrap()
}

fn reading<'a>(q: &'a [f64], qd: &'a [f64]) -> Reading<'a> {
    Reading {
        q_s: q,
        qd_s: qd,
        tau_s: &ZERO,
    }
}

#[test]
fn holds_with_gravity_then_pulls_towards_the_target() {
    let mut l = law();
    let r = reading(&Q0, &ZERO);
    l.start(&r).unwrap();
    let mut tau = [0.0; 7];
    l.step(&r, &mut tau).unwrap();
    let model = Model::gen3();
    let g = gravity(
        &model,
        &mut Data::new(&model),
        &JointVector::from_column_slice(&Q0),
    )
    .clone();
    for i in 0..7 {
        assert!((tau[i] - g[i]).abs() < 1e-12, "hold = g at joint {i}");
    }
    let mut q_d = Q0;
    q_d[1] += 0.1;
    l.set_setpoint(&Setpoint::Joint {
        q_d: &q_d,
        qd_d: None,
    })
    .unwrap();
    l.step(&r, &mut tau).unwrap();
    // K_p = 20 Nm/rad on joint 2 (Gen3 defaults): 2 Nm above gravity.
    assert!((tau[1] - g[1] - 2.0).abs() < 1e-9, "{} vs {}", tau[1], g[1]);
    // Damping opposes the measured velocity.
    let mut qd = ZERO;
    qd[0] = 0.5;
    l.step(&reading(&Q0, &qd), &mut tau).unwrap();
    assert!((tau[0] - g[0] + 1.0).abs() < 1e-9, "{}", tau[0]);
}

#[test]
fn refused_setpoints_change_nothing_and_say_why() {
    let mut l = law();
    l.start(&reading(&Q0, &ZERO)).unwrap();
    let before = l.q_d().clone();
    let e = l
        .set_setpoint(&Setpoint::Task {
            position: Vector3::new(0.4, 0.0, 0.4),
            orientation: UnitQuaternion::identity().into_inner(),
        })
        .unwrap_err();
    assert!(matches!(
        e,
        SetpointError::NotSupported { kind: "task", .. }
    ));
    assert!(
        e.to_string().contains("accepts joint setpoints only"),
        "{e}"
    );
    let mut far = Q0;
    far[3] += 1.0;
    let e = l
        .set_setpoint(&Setpoint::Joint {
            q_d: &far,
            qd_d: None,
        })
        .unwrap_err();
    assert!(
        matches!(e, SetpointError::JointStep { index: 3, .. }),
        "{e}"
    );
    let mut outside = Q0;
    outside[1] = 3.0;
    let e = l
        .set_setpoint(&Setpoint::Joint {
            q_d: &outside,
            qd_d: None,
        })
        .unwrap_err();
    assert!(
        matches!(e, SetpointError::OutsideLimits { index: 1, .. }),
        "{e}"
    );
    assert_eq!(l.q_d(), &before);
}

#[test]
fn node_cycles_with_the_custom_law_allocate_nothing() {
    let mut node = ControlNode::new(law(), 20).unwrap();
    let mut s = Sensors::new(7, BackendKind::Sim).unwrap();
    s.hal_instance_id = 1;
    s.q_s_mut().copy_from_slice(&Q0);
    let mut goal = Q0;
    goal[1] += 0.05;
    let mut sp = wire::Setpoint::joint(&goal, None).unwrap();
    sp.seq = 1;
    // First sample: start (outside the counted region, like a process start).
    s.seq = 1;
    assert_eq!(node.on_sensors(&s, 1_000_000).unwrap(), Cycle::Command);
    let (allocs, ()) = alloc_count::count(|| {
        for k in 2..2002u64 {
            if k == 100 {
                node.on_setpoint(&sp);
            }
            s.seq = k;
            let c = node.on_sensors(&s, k * 1_000_000).unwrap();
            assert_eq!(c, Cycle::Command);
            let _ = node.take_reply();
        }
    });
    assert_eq!(allocs, 0);
    assert_eq!(node.stats().setpoints_accepted, 1);
    // The status shows the measurement where the nominal state would be.
    assert_eq!(&node.status().q_n[..7], &Q0);
    assert!(node.status().f[..7].iter().all(|&f| f == 0.0));
    assert!(node.torques().tau_c[..7].iter().all(|t| t.is_finite()));
}
