//! The formulation's laws behind [`Law`]: [`JointSpaceLaw`] and
//! [`TaskSpaceLaw`] give bit for bit the numbers [`Controller`] gives in
//! their mode, hold in their own space whatever the configuration's
//! `hold`, and refuse the other kind of setpoint without changing their
//! target; a step through the trait writes τ_c into the caller's buffer.

use controller::{
    Controller, ControllerConfig, JointSpaceLaw, Law, Mode, Reading, Setpoint, SetpointError,
    TaskSpaceLaw,
};
use model::Model;
use nalgebra::{UnitQuaternion, Vector3};

const Q_S: [f64; 7] = [0.1, 0.5, -0.3, 1.2, 0.4, -0.8, 0.9];
const QD_S: [f64; 7] = [0.02, -0.01, 0.03, 0.01, -0.04, 0.02, 0.05];
const TAU_S: [f64; 7] = [0.5, -12.0, 0.4, -5.0, 0.2, -0.6, 0.1];

fn reading(k: usize) -> ([f64; 7], [f64; 7], [f64; 7]) {
    // A reading that changes from step to step, so the state matters.
    let s = (k as f64 * 0.01).sin();
    (
        Q_S.map(|q| q + 0.01 * s),
        QD_S.map(|v| v * (1.0 + s)),
        TAU_S.map(|t| t + 0.1 * s),
    )
}

fn run<L: Law>(law: &mut L, reference: &mut Controller, setpoint: &Setpoint<'_>) {
    let (q, qd, tau) = reading(0);
    let r = Reading {
        q_s: &q,
        qd_s: &qd,
        tau_s: &tau,
    };
    law.start(&r).unwrap();
    reference.start(&r).unwrap();
    law.set_setpoint(setpoint).unwrap();
    reference.set_setpoint(setpoint).unwrap();
    let mut tau_c = [0.0; 7];
    for k in 0..500 {
        let (q, qd, tau) = reading(k);
        let r = Reading {
            q_s: &q,
            qd_s: &qd,
            tau_s: &tau,
        };
        law.step(&r, &mut tau_c).unwrap();
        let out = reference.step(&r).unwrap();
        assert_eq!(tau_c.as_slice(), out.tau_c.as_slice(), "step {k}");
        let st = law.status();
        assert_eq!(st.q_n.unwrap(), out.q_n.as_slice());
        assert_eq!(st.qd_n.unwrap(), out.qd_n.as_slice());
        assert_eq!(st.f.unwrap(), out.f.as_slice());
        assert_eq!(st.tau_task.unwrap(), out.tau_task.as_slice());
        assert_eq!(st.mode, out.mode);
    }
}

fn gen3() -> (ControllerConfig, Model) {
    (ControllerConfig::gen3_default(), Model::gen3())
}

#[test]
fn joint_space_law_is_the_controller_in_joint_mode() {
    let (c, m) = gen3();
    let mut law = JointSpaceLaw::new(&c, m.clone()).unwrap();
    let mut reference = Controller::new(&c, m).unwrap();
    let q_d = [0.2, 0.6, -0.2, 1.3, 0.5, -0.7, 1.0];
    run(
        &mut law,
        &mut reference,
        &Setpoint::Joint {
            q_d: &q_d,
            qd_d: None,
        },
    );
    assert_eq!(law.status().mode, Mode::Joint);
    assert!(
        law.status().x_n.is_none(),
        "joint mode: the node computes FK"
    );
}

#[test]
fn task_space_law_is_the_controller_in_task_mode() {
    // No step bound: the target is far from this reading's pose.
    let c = ControllerConfig::gen3_default()
        .merged_with_toml("[setpoint_step]\nenabled = false\n")
        .unwrap();
    let mut law = TaskSpaceLaw::new(&c, Model::gen3()).unwrap();
    let mut reference = Controller::new(&c, Model::gen3()).unwrap();
    let orientation = *UnitQuaternion::from_euler_angles(3.0, 0.1, 0.2).quaternion();
    let sp = Setpoint::Task {
        position: Vector3::new(0.45, 0.05, 0.35),
        orientation,
    };
    run(&mut law, &mut reference, &sp);
    assert_eq!(law.status().mode, Mode::Task);
    assert_eq!(law.status().x_n.unwrap(), law.controller().output().x_n);
}

#[test]
fn single_mode_laws_hold_in_their_own_space_and_refuse_the_other_kind() {
    let (c, m) = gen3();
    // The configuration says hold in task space; the joint law holds in joint space.
    let c = c.merged_with_toml("hold = \"task\"\n").unwrap();
    let (q, qd, tau) = reading(0);
    let r = Reading {
        q_s: &q,
        qd_s: &qd,
        tau_s: &tau,
    };
    let mut joint = JointSpaceLaw::new(&c, m.clone()).unwrap();
    joint.start(&r).unwrap();
    let mut tau_c = [0.0; 7];
    joint.step(&r, &mut tau_c).unwrap();
    assert_eq!(joint.status().mode, Mode::Joint);
    let before = joint.controller().output().q_d.clone();
    let e = joint
        .set_setpoint(&Setpoint::Task {
            position: Vector3::new(0.4, 0.0, 0.4),
            orientation: *UnitQuaternion::identity().quaternion(),
        })
        .unwrap_err();
    assert!(
        matches!(
            e,
            SetpointError::NotSupported {
                kind: "task",
                accepted: "joint",
                ..
            }
        ),
        "{e}"
    );
    assert!(
        e.to_string()
            .contains("joint-space law accepts joint setpoints only"),
        "{e}"
    );
    joint.step(&r, &mut tau_c).unwrap();
    assert_eq!(joint.controller().mode(), Mode::Joint);
    assert_eq!(joint.controller().output().q_d, before);

    let c = c.merged_with_toml("hold = \"joint\"\n").unwrap();
    let mut task = TaskSpaceLaw::new(&c, m).unwrap();
    task.start(&r).unwrap();
    task.step(&r, &mut tau_c).unwrap();
    assert_eq!(task.status().mode, Mode::Task);
    let e = task
        .set_setpoint(&Setpoint::Joint {
            q_d: &Q_S,
            qd_d: None,
        })
        .unwrap_err();
    assert!(
        matches!(
            e,
            SetpointError::NotSupported {
                kind: "joint",
                accepted: "task",
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(task.controller().mode(), Mode::Task);
}
