//! The unit tests of [`super`].

use super::*;

fn args(duration: f64) -> RunArgs {
    RunArgs {
        duration,
        robot: robots::DEFAULT_ROBOT.into(),
        q0: None,
        current: None,
        zero_current: false,
        rigid: false,
        frictionless: false,
        no_rotor_inertia: false,
        no_limits: false,
        seed: None,
        out: None,
    }
}

fn csv(a: &RunArgs) -> String {
    let mut buf = Vec::new();
    run_to(a, &mut buf).unwrap();
    String::from_utf8(buf).unwrap()
}

#[test]
fn writes_a_header_and_one_row_per_period() {
    let mut a = args(0.05);
    a.q0 = Some("0,0.5,0,-1,0,0.5,0".into());
    let text = csv(&a);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 51);
    let header: Vec<&str> = lines[0].split(',').collect();
    assert_eq!(header.len(), 1 + 5 * 7);
    assert_eq!(header[0], "t");
    assert_eq!(header[1], "q_1");
    assert_eq!(header[8], "qd_1");
    assert_eq!(header[15], "theta_1");
    assert_eq!(header[22], "thetad_1");
    assert_eq!(header[35], "tau_j_7");
    let last: Vec<f64> = lines[50].split(',').map(|x| x.parse().unwrap()).collect();
    assert!((last[0] - 0.05).abs() < 1e-9);
    assert_eq!(last.len(), 36);
    // The arm moved under gravity from the given start.
    assert!((last[2] - 0.5).abs() > 1e-5, "q_2 = {}", last[2]);
}

#[test]
fn current_and_switches_reach_the_plant() {
    let mut a = args(0.02);
    a.current = Some("0.5,0,0,0,0,0,0".into());
    a.rigid = true;
    a.frictionless = true;
    let text = csv(&a);
    let last: Vec<f64> = text
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    // Rigid: theta = q.
    assert_eq!(last[1], last[15]);
    // 5.5 Nm on joint 1 turns it.
    assert!(last[8] > 0.0, "qd_1 = {}", last[8]);
}

#[test]
fn bad_arguments_are_refused_with_their_names() {
    let mut a = args(0.01);
    a.current = Some("1,2".into());
    assert!(
        run_to(&a, Vec::new())
            .unwrap_err()
            .to_string()
            .contains("--current has 2 values")
    );
    // --no-rotor-inertia implies --rigid, so it runs on its own.
    let mut a = args(0.01);
    a.no_rotor_inertia = true;
    let mut out = Vec::new();
    run_to(&a, &mut out).unwrap();
    assert_eq!(String::from_utf8(out).unwrap().lines().count(), 11);
    assert!(
        run_to(&args(-1.0), Vec::new())
            .unwrap_err()
            .to_string()
            .contains("--duration -1")
    );
}
