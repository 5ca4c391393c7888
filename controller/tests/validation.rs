//! Every validation error: configuration, setpoint and reading. Each names
//! the field and the value; a rejected setpoint leaves the previous one.

use crate::common;

use common::gen3_pure;
use controller::{
    ConfigError, Controller, ControllerConfig, Reading, Setpoint, SetpointError, StepError,
};
use model::Model;
use nalgebra::{Quaternion, Vector3};

fn config_error(toml: &str) -> ConfigError {
    let cfg = ControllerConfig::gen3_default()
        .merged_with_toml(toml)
        .unwrap();
    Controller::new(&cfg, Model::gen3())
        .map(|_| ())
        .unwrap_err()
}

/// The error and its message, which must name `field` and `value`.
fn expect(toml: &str, field: &str, value: &str) -> ConfigError {
    let e = config_error(toml);
    let msg = e.to_string();
    assert!(
        msg.contains(field) && msg.contains(value),
        "{toml:?} -> {msg}"
    );
    e
}

#[test]
fn scalars_out_of_range() {
    for (toml, field, value) in [
        ("alpha = 1.0", "alpha", "1"),
        ("alpha = -0.1", "alpha", "-0.1"),
        ("dt = 0.0", "dt", "0"),
        ("dt = -0.001", "dt", "-0.001"),
    ] {
        let e = expect(toml, field, value);
        assert!(matches!(e, ConfigError::OutOfRange { .. }), "{e:?}");
        assert!(e.to_string().contains("accepted"), "{e}");
    }
}

#[test]
fn non_finite_values() {
    for (toml, field) in [
        ("alpha = nan", "alpha"),
        ("dt = inf", "dt"),
        ("[gains]\nkl = [1, 2, 3, nan, 5, 6, 7]", "gains.kl[3]"),
        ("[gains]\nkd = inf", "gains.kd"),
        ("[gains]\nktd = [1, 1, 1, 1, 1, -inf]", "gains.ktd[5]"),
    ] {
        let e = config_error(toml);
        assert!(
            matches!(e, ConfigError::NonFinite { field: ref f, .. } if f == field),
            "{toml}: {e:?}"
        );
    }
}

#[test]
fn ks_and_kr_must_be_positive_definite() {
    let e = expect(
        "[gains]\nks = [4000, 4000, 0, 4000, 3500, 3500, 3500]",
        "gains.ks[2]",
        "0",
    );
    assert!(matches!(e, ConfigError::OutOfRange { .. }));
    expect("[gains]\nkr = -0.3", "gains.kr", "-0.3");
    // Full and indefinite: [[1, 2], [2, 1]] blocks have eigenvalue -1.
    let mut rows = vec![vec![0.0; 7]; 7];
    for (i, row) in rows.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    rows[0][1] = 2.0;
    rows[1][0] = 2.0;
    let e = config_error(&format!("[gains]\nks = {rows:?}"));
    match e {
        ConfigError::NotDefinite {
            ref field,
            min_eigenvalue,
            accepted,
        } => {
            assert_eq!(field, "gains.ks");
            assert!((min_eigenvalue + 1.0).abs() < 1e-9);
            assert_eq!(accepted, "positive definite");
        }
        other => panic!("{other:?}"),
    }
    let e = config_error(&format!("[gains]\nkr = {rows:?}"));
    assert!(
        matches!(e, ConfigError::NotDefinite { ref field, .. } if field == "gains.kr"),
        "{e:?}"
    );
    // Singular (semi-definite) is not enough for an inverse.
    let e = config_error("[gains]\nkr = [0.3, 0.3, 0.3, 0.3, 0.18, 0.18, 0.0]");
    assert!(
        matches!(e, ConfigError::OutOfRange { ref field, .. } if field == "gains.kr[6]"),
        "{e:?}"
    );
}

#[test]
fn full_matrices_must_be_symmetric() {
    let mut rows = vec![vec![0.0; 7]; 7];
    for (i, row) in rows.iter_mut().enumerate() {
        row[i] = 10.0;
    }
    rows[2][4] = 1.0;
    let e = config_error(&format!("[gains]\nkp = {rows:?}"));
    assert!(
        matches!(e, ConfigError::NotSymmetric { ref field, row: 2, col: 4, .. } if field == "gains.kp"),
        "{e:?}"
    );
}

#[test]
fn kp_kd_ktp_ktd_must_be_positive_semi_definite() {
    // Zero is allowed (semi-definite), negative is not.
    let cfg = ControllerConfig::gen3_default()
        .merged_with_toml("[gains]\nkp = 0.0\nkd = 0.0\nktp = 0.0\nktd = 0.0")
        .unwrap();
    assert!(Controller::new(&cfg, Model::gen3()).is_ok());
    expect(
        "[gains]\nkp = [20, 20, 20, -1, 10, 10, 10]",
        "gains.kp[3]",
        "-1",
    );
    expect("[gains]\nkd = -2", "gains.kd", "-2");
    expect(
        "[gains]\nktp = [200, 200, -200, 100, 100, 100]",
        "gains.ktp[2]",
        "-200",
    );
    let mut rows = vec![vec![0.0; 6]; 6];
    rows[0][0] = 1.0;
    rows[0][1] = 2.0;
    rows[1][0] = 2.0;
    rows[1][1] = 1.0;
    let e = config_error(&format!("[gains]\nktd = {rows:?}"));
    assert!(
        matches!(e, ConfigError::NotDefinite { ref field, accepted: "positive semi-definite", .. } if field == "gains.ktd"),
        "{e:?}"
    );
}

#[test]
fn sizes_must_match_the_robot() {
    for (toml, field) in [
        ("[gains]\nkl = [1, 2, 3, 4, 5, 6]", "gains.kl"),
        ("[gains]\nklp = [[1, 0], [0, 1]]", "gains.klp"),
        ("[gains]\nktp = [1, 1, 1, 1, 1, 1, 1]", "gains.ktp"),
        ("[torque_limit]\nmax = [1, 2]", "torque_limit.max"),
        (
            "[null_space]\nenabled = true\nposture = [0, 0]",
            "null_space.posture",
        ),
    ] {
        let e = config_error(toml);
        assert!(
            matches!(e, ConfigError::WrongSize { field: ref f, .. } if f == field),
            "{toml}: {e:?}"
        );
        assert!(e.to_string().contains("accepted"), "{e}");
    }
}

#[test]
fn extension_values_out_of_range() {
    for (toml, field) in [
        ("[torque_limit]\nmax = 0.0", "torque_limit.max"),
        (
            "[torque_rate_limit]\nenabled = true\nmax_rate = [1000, 1000, 1000, 0, 1000, 1000, 1000]",
            "torque_rate_limit.max_rate[3]",
        ),
        (
            "[setpoint_filter]\nenabled = true\ntime_constant = 0.0",
            "setpoint_filter.time_constant",
        ),
        (
            "[null_space]\nenabled = true\nlambda = 0.0",
            "null_space.lambda",
        ),
        (
            "[null_space]\nenabled = true\ndamping = -1.0",
            "null_space.damping",
        ),
        (
            "[joint_limit_push]\nenabled = true\nmargin = -0.1",
            "joint_limit_push.margin",
        ),
    ] {
        let e = config_error(toml);
        assert!(
            matches!(e, ConfigError::OutOfRange { field: ref f, .. } if f == field),
            "{toml}: {e:?}"
        );
    }
}

#[test]
fn unknown_end_frame() {
    let e = config_error("end_frame = \"no_such_link\"");
    assert!(matches!(e, ConfigError::UnknownFrame(_)));
    assert!(
        e.to_string().contains("no_such_link") && e.to_string().contains("end_effector_link"),
        "{e}"
    );
    // A known frame is accepted.
    let cfg = ControllerConfig::gen3_default()
        .merged_with_toml("end_frame = \"bracelet_link\"")
        .unwrap();
    assert!(Controller::new(&cfg, Model::gen3()).is_ok());
}

fn running() -> Controller {
    let mut c = Controller::new(&gen3_pure(), Model::gen3()).unwrap();
    let z = [0.0; 7];
    c.start(&Reading {
        q_s: &z,
        qd_s: &z,
        tau_s: &z,
    })
    .unwrap();
    c
}

#[test]
// Long because it is one table of refused setpoints, each checked to
// leave the previous setpoint in force.
fn setpoint_errors_keep_the_previous_setpoint() {
    let mut c = running();
    let good = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7];
    c.set_setpoint(&Setpoint::Joint {
        q_d: &good,
        qd_d: None,
    })
    .unwrap();
    let mut nan = good;
    nan[3] = f64::NAN;
    let mut outside = good;
    outside[1] = 2.5; // joint_2 limit is ±2.24 rad
    let fast = [0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0]; // joint_6 limit 1.2218 rad/s
    let unit = *nalgebra::UnitQuaternion::identity().quaternion();
    let cases: Vec<(Setpoint, &str)> = vec![
        (
            Setpoint::Joint {
                q_d: &good[..6],
                qd_d: None,
            },
            "q_d has 6 values",
        ),
        (
            Setpoint::Joint {
                q_d: &nan,
                qd_d: None,
            },
            "q_d[3] = NaN",
        ),
        (
            Setpoint::Joint {
                q_d: &outside,
                qd_d: None,
            },
            "q_d[1] = 2.5",
        ),
        (
            Setpoint::Joint {
                q_d: &good,
                qd_d: Some(&fast),
            },
            "qd_d[5] = 2",
        ),
        (
            Setpoint::Joint {
                q_d: &good,
                qd_d: Some(&fast[..3]),
            },
            "qd_d has 3 values",
        ),
        (
            Setpoint::Task {
                position: Vector3::new(0.3, f64::INFINITY, 0.2),
                orientation: unit,
            },
            "position[1] = inf",
        ),
        (
            Setpoint::Task {
                position: Vector3::new(0.3, 0.0, 0.2),
                orientation: Quaternion::new(1.1, 0.0, 0.0, 0.0),
            },
            "norm 1.1",
        ),
        (
            Setpoint::Task {
                position: Vector3::new(0.3, 0.0, 0.2),
                orientation: Quaternion::new(f64::NAN, 0.0, 0.0, 0.0),
            },
            "orientation[0] = NaN",
        ),
    ];
    for (sp, text) in &cases {
        let e = c.set_setpoint(sp).unwrap_err();
        assert!(
            e.to_string().contains(text),
            "{e} does not contain {text:?}"
        );
        let z = [0.0; 7];
        let out = c
            .step(&Reading {
                q_s: &z,
                qd_s: &z,
                tau_s: &z,
            })
            .unwrap();
        assert_eq!(
            out.q_d.as_slice(),
            &good,
            "previous setpoint kept after {e}"
        );
        assert_eq!(out.mode, controller::Mode::Joint);
    }
    assert!(
        matches!(c.set_setpoint(&cases[2].0), Err(SetpointError::OutsideLimits { index: 1, ref joint, .. }) if joint == "joint_2")
    );
    // A continuous joint accepts any finite target.
    let mut far = good;
    far[0] = 40.0;
    c.set_setpoint(&Setpoint::Joint {
        q_d: &far,
        qd_d: None,
    })
    .unwrap();
    // Tiny quaternion round-off is accepted.
    c.set_setpoint(&Setpoint::Task {
        position: Vector3::new(0.3, 0.0, 0.2),
        orientation: Quaternion::new(1.0 + 1e-9, 0.0, 0.0, 0.0),
    })
    .unwrap();
    c.stop();
    assert_eq!(
        c.set_setpoint(&Setpoint::Joint {
            q_d: &good,
            qd_d: None
        }),
        Err(SetpointError::NotRunning)
    );
}

#[test]
fn reading_errors() {
    let mut c = Controller::new(&gen3_pure(), Model::gen3()).unwrap();
    let z = [0.0; 7];
    assert_eq!(
        c.step(&Reading {
            q_s: &z,
            qd_s: &z,
            tau_s: &z
        })
        .unwrap_err(),
        StepError::NotRunning
    );
    assert!(matches!(
        c.start(&Reading {
            q_s: &z[..5],
            qd_s: &z,
            tau_s: &z
        }),
        Err(StepError::WrongLength {
            field: "q_s",
            got: 5,
            expected: 7
        })
    ));
    c.start(&Reading {
        q_s: &z,
        qd_s: &z,
        tau_s: &z,
    })
    .unwrap();
    let mut bad = z;
    bad[4] = f64::NAN;
    let e = c
        .step(&Reading {
            q_s: &z,
            qd_s: &bad,
            tau_s: &z,
        })
        .unwrap_err();
    assert!(
        matches!(
            e,
            StepError::NonFinite {
                field: "qd_s",
                index: 4,
                ..
            }
        ),
        "{e:?}"
    );
    let e = c
        .step(&Reading {
            q_s: &z,
            qd_s: &z,
            tau_s: &z[..6],
        })
        .unwrap_err();
    assert!(e.to_string().contains("tau_s has 6 values"), "{e}");
    // A rejected reading changes nothing: the next good step is the first step.
    let first = c
        .step(&Reading {
            q_s: &z,
            qd_s: &z,
            tau_s: &z,
        })
        .unwrap()
        .clone();
    let mut d = Controller::new(&gen3_pure(), Model::gen3()).unwrap();
    d.start(&Reading {
        q_s: &z,
        qd_s: &z,
        tau_s: &z,
    })
    .unwrap();
    assert_eq!(
        d.step(&Reading {
            q_s: &z,
            qd_s: &z,
            tau_s: &z
        })
        .unwrap(),
        &first
    );
}
