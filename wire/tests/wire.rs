//! The wire contract: sizes, alignment, type names, constructors, checks.

use wire::iceoryx2::prelude::ZeroCopySend;
use wire::service::{self, Namespace, NamespaceError};
use wire::*;

/// Type name, size and alignment of one sample, checked against the
/// derive's type name.
fn layout<T: WireSample>() -> (&'static str, usize, usize) {
    // SAFETY: type_name is unsafe only because implementors promise it is
    // unique; reading it is harmless.
    let derived = unsafe { <T as ZeroCopySend>::type_name() };
    assert_eq!(
        derived,
        T::TYPE_NAME,
        "#[type_name] and WireSample::TYPE_NAME differ"
    );
    (T::TYPE_NAME, size_of::<T>(), align_of::<T>())
}

#[test]
fn every_sample_has_its_documented_layout_and_versioned_name() {
    let table = [
        layout::<Readings>(),
        layout::<Currents>(),
        layout::<Sensors>(),
        layout::<Torques>(),
        layout::<Setpoint>(),
        layout::<Status>(),
        layout::<Wrench>(),
        layout::<Truth>(),
    ];
    let expected = [
        ("pliant/Readings/v2", 568),
        ("pliant/Currents/v1", 176),
        ("pliant/Sensors/v2", 496),
        ("pliant/Torques/v2", 192),
        ("pliant/Setpoint/v2", 392),
        ("pliant/Status/v1", 792),
        ("pliant/Wrench/v1", 136),
        ("pliant/Truth/v1", 928),
    ];
    for ((name, size, align), (want_name, want_size)) in table.iter().zip(expected) {
        assert_eq!(*name, want_name);
        assert_eq!(*size, want_size, "{name}");
        assert_eq!(*align, 8, "{name}");
        let version = name.rsplit_once("/v").map(|(_, v)| v);
        assert!(
            name.starts_with("pliant/") && version.is_some_and(|v| v.parse::<u32>().is_ok()),
            "{name}: pliant/<Type>/v<N>"
        );
    }
    let mut names: Vec<_> = table.iter().map(|t| t.0).collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), table.len(), "type names must be unique");
}

#[test]
fn samples_are_copy_and_fixed_size() {
    // Compile-time: Copy, Sized, and no pointer-carrying field (ZeroCopySend).
    const fn fixed<T: Copy + Sized + ZeroCopySend>() -> usize {
        size_of::<T>()
    }
    const SIZES: [usize; 8] = [
        fixed::<Readings>(),
        fixed::<Currents>(),
        fixed::<Sensors>(),
        fixed::<Torques>(),
        fixed::<Setpoint>(),
        fixed::<Status>(),
        fixed::<Wrench>(),
        fixed::<Truth>(),
    ];
    assert!(SIZES.iter().all(|&s| s > 0 && s % 8 == 0));
    assert_eq!(MAX_JOINTS, 16);
}

#[test]
fn constructors_take_the_active_count_and_slices_follow_it() {
    for n in [1, 3, 7, MAX_JOINTS] {
        let s = Sensors::new(n, BackendKind::Real).unwrap();
        assert_eq!(
            (s.n_joints(), s.q_s().len(), s.qd_s().len(), s.tau_s().len()),
            (n, n, n, n)
        );
        assert_eq!(s.backend().unwrap(), BackendKind::Real);
        assert_eq!(Readings::new(n).unwrap().current().len(), n);
        assert_eq!(Currents::new(n).unwrap().current().len(), n);
        assert_eq!(Torques::new(n, ControlMode::Task).unwrap().tau_c().len(), n);
        assert_eq!(Truth::new(n).unwrap().tau_ext().len(), n);
        let st = Status::new(n, ControllerState::Running, ControlMode::Joint).unwrap();
        assert_eq!(st.q_n().len(), n);
        assert_eq!(st.x_n_orientation, [1.0, 0.0, 0.0, 0.0]);
    }
    for bad in [0, MAX_JOINTS + 1] {
        let err = Sensors::new(bad, BackendKind::Sim).unwrap_err();
        assert_eq!(err.value, bad);
        assert!(err.to_string().contains("1..=16"), "{err}");
    }
    let mut t = Torques::new(2, ControlMode::Joint).unwrap();
    t.tau_c_mut().copy_from_slice(&[1.0, -1.0]);
    assert_eq!(&t.tau_c[..3], &[1.0, -1.0, 0.0]);
}

#[test]
fn check_refuses_what_a_receiver_must_not_trust() {
    let mut s = Sensors::new(7, BackendKind::Sim).unwrap();
    assert!(s.check().is_ok());
    s.n_joints = 17;
    assert_eq!(
        s.check(),
        Err(WireError::TooManyJoints {
            sample: "pliant/Sensors/v2",
            value: 17
        })
    );
    // Accessors stay in bounds even on a corrupt count.
    assert_eq!(s.q_s().len(), MAX_JOINTS);
    s.n_joints = 7;
    s.backend_kind = 9;
    let err = s.check().unwrap_err();
    assert!(
        err.to_string().contains("backend_kind") && err.to_string().contains('9'),
        "{err}"
    );

    let mut st = Status::new(7, ControllerState::SensorsLost, ControlMode::Task).unwrap();
    assert_eq!(st.controller_state().unwrap(), ControllerState::SensorsLost);
    st.state = 0;
    assert!(matches!(
        st.check(),
        Err(WireError::UnknownCode { field: "state", .. })
    ));
    let mut t = Torques::new(7, ControlMode::Joint).unwrap();
    t.mode = 3;
    assert!(matches!(
        t.check(),
        Err(WireError::UnknownCode { field: "mode", .. })
    ));
    // A zeroed (Default) torque command has no mode: not a valid command.
    assert!(Torques::default().check().is_err());
}

#[test]
fn setpoints_are_validated_not_clamped() {
    let q = [0.0, 0.26, 3.0, -2.27, 0.0, 0.96, 1.5];
    let s = Setpoint::joint(&q, None).unwrap();
    assert_eq!(s.validate(7).unwrap(), ControlMode::Joint);
    assert_eq!(s.q_d(), &q);
    assert_eq!(s.qd_d(), &[0.0; 7]);
    assert!(matches!(
        s.validate(6),
        Err(SetpointError::WrongJointCount {
            value: 7,
            expected: 6
        })
    ));
    let mut nan = q;
    nan[3] = f64::NAN;
    let err = Setpoint::joint(&nan, None).unwrap_err();
    assert!(matches!(
        err,
        SetpointError::NonFinite {
            field: "q_d",
            index: 3,
            ..
        }
    ));
    assert!(err.to_string().contains("q_d[3]"), "{err}");
    assert!(matches!(
        Setpoint::joint(&q, Some(&[0.0; 6])),
        Err(SetpointError::WrongJointCount {
            value: 6,
            expected: 7
        })
    ));
    assert!(matches!(
        Setpoint::joint(&[], None),
        Err(SetpointError::JointCount(_))
    ));

    let half = std::f64::consts::FRAC_1_SQRT_2;
    let p = Setpoint::pose([0.5, 0.0, 0.4], [half, half, 0.0, 0.0]).unwrap();
    assert_eq!(p.validate(7).unwrap(), ControlMode::Task);
    assert_eq!(p.x_d_orientation[0], half, "w first");
    let err = Setpoint::pose([0.5, 0.0, 0.4], [1.0, 0.1, 0.0, 0.0]).unwrap_err();
    assert!(matches!(err, SetpointError::NotUnitQuaternion { norm } if norm > 1.0));
    assert!(err.to_string().contains("w, x, y, z"), "{err}");
    assert!(Setpoint::pose([f64::INFINITY, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]).is_err());
    let mut unknown = p;
    unknown.mode = 0;
    assert!(matches!(unknown.validate(7), Err(SetpointError::Wire(_))));
}

#[test]
fn wrench_carries_a_link_name() {
    let w = Wrench::new("bracelet_link", [10.0, 0.0, -5.0], [0.0; 3], 500_000_000).unwrap();
    assert_eq!(w.link().unwrap(), "bracelet_link");
    assert!(w.check().is_ok());
    assert!(matches!(
        Wrench::new("", [0.0; 3], [0.0; 3], 1),
        Err(WrenchError::LinkName { .. })
    ));
    let long = "x".repeat(LINK_NAME_CAPACITY + 1);
    let err = Wrench::new(&long, [0.0; 3], [0.0; 3], 1).unwrap_err();
    assert!(err.to_string().contains("1..=64"), "{err}");
    assert!(Wrench::new(&"y".repeat(LINK_NAME_CAPACITY), [0.0; 3], [0.0; 3], 1).is_ok());
    assert!(matches!(
        Wrench::new("l", [0.0, f64::NAN, 0.0], [0.0; 3], 1),
        Err(WrenchError::NonFinite {
            field: "force",
            index: 1,
            ..
        })
    ));
    let mut bad = w;
    bad.link_name[20] = b'z'; // text after the NUL padding
    assert!(matches!(bad.check(), Err(WireError::InvalidText { .. })));
}

#[test]
fn monotonic_clock_moves_forward() {
    let a = monotonic_ns();
    let b = monotonic_ns();
    assert!(a > 0 && b >= a);
}

#[test]
fn robot_names_are_validated() {
    assert_eq!(
        Namespace::new("gen3_left-1").unwrap().as_str(),
        "gen3_left-1"
    );
    let err = Namespace::new("gen3/left").unwrap_err();
    assert_eq!(
        err,
        NamespaceError::Character {
            value: "gen3/left".into(),
            bad: '/'
        }
    );
    let msg = err.to_string();
    assert!(
        msg.contains("gen3/left") && msg.contains("A-Z a-z 0-9 _ -"),
        "{msg}"
    );
    assert!(matches!(
        Namespace::new(""),
        Err(NamespaceError::Length { len: 0, .. })
    ));
    assert!(Namespace::new(&"a".repeat(65)).is_err());
    assert!(Namespace::new("é").is_err());
    assert!("ok".parse::<Namespace>().is_ok());
}

#[test]
fn the_service_graph_is_in_one_place() {
    let r = Namespace::new("gen3").unwrap();
    let all = service::all(&r);
    let names: Vec<_> = all.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "pliant/gen3/plant/readings",
            "pliant/gen3/hal/currents",
            "pliant/gen3/hal/sensors",
            "pliant/gen3/controller/torques",
            "pliant/gen3/tools/setpoint",
            "pliant/gen3/controller/setpoint_reply",
            "pliant/gen3/controller/status",
            "pliant/gen3/tools/wrench",
            "pliant/gen3/plant/truth",
            "pliant/gen3/hal/owner",
        ]
    );
    assert!(all.iter().all(|s| s.name.starts_with(&r.prefix())));
    // Commands: one publisher, no history (a stale command is never replayed).
    for s in [service::torques(&r).info(), service::currents(&r).info()] {
        assert_eq!((s.max_publishers, s.history), (1, 0), "{}", s.name);
    }
    assert_eq!(service::sensors(&r).max_publishers, 2, "hot-swap overlap");
    // Arm ownership: one HAL at a time, whatever its backend.
    let owner = service::hal_owner(&r).info();
    assert_eq!(
        (owner.max_publishers, owner.type_name),
        (1, "pliant/HalOwner/v1")
    );
    assert_eq!(service::setpoint(&r).history, 1);
    assert_eq!(service::sensors(&r).info().type_name, "pliant/Sensors/v2");
    let s = service::status(&r);
    assert_eq!(s.buffer_size(service::Buffer::Latest), 2);
    assert_eq!(s.buffer_size(service::Buffer::All), s.max_buffer);
}
