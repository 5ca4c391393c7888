//! Issue "Three processes, one loop": the real binaries over real iceoryx2
//! shared memory, in lockstep, each test in its own namespace.

use controller::ControllerConfig;
use model::math::JointVector;
use model::{Data, Model, forward_kinematics, frame_placement};
use sim_plant::PlantParams;
use system::SetpointAnswer;
use tests::{Extra, args};
use tools::demo::observer_bound;
use wire::{Setpoint, Truth};

const N: usize = 7;

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn holds_under_gravity() {
    let _machine = tests::shared();
    let mut s = tests::start("hold", &Extra::default());
    s.wait_running(tests::STARTUP).unwrap();
    let q0 = s.truth().q;
    let mut drift: f64 = 0.0;
    s.advance_with(5.0, |t: &Truth| {
        drift = drift.max(max_abs_diff(&t.q[..N], &q0[..N]))
    })
    .unwrap();
    println!("link drift over 5 s simulated: {drift:.3e} rad");
    assert!(drift <= 1e-3, "drift {drift} rad");
    s.into_processes().stop_and_check_clean();
}

#[test]
fn frictionless_joint_step_reaches_its_setpoint() {
    let _machine = tests::shared();
    let mut s = tests::start(
        "jstep",
        &Extra {
            plant: args(&["--frictionless"]),
            ..Default::default()
        },
    );
    s.wait_running(tests::STARTUP).unwrap();
    let q0 = s.truth().q;
    let q_d: Vec<f64> = (0..N)
        .map(|i| q0[i] + if i % 2 == 0 { 0.2 } else { -0.2 })
        .collect();
    assert_eq!(
        s.send_setpoint(Setpoint::joint(&q_d, None).unwrap(), tests::ANSWER)
            .unwrap(),
        SetpointAnswer::Accepted
    );
    s.advance(5.0).unwrap();
    let err = max_abs_diff(&s.truth().q[..N], &q_d);
    println!("frictionless joint step: max |q - q_d| = {err:.3e} rad");
    assert!(err <= 1e-3, "joint step error {err}");
    s.into_processes().stop_and_check_clean();
}

#[test]
fn frictionless_task_move_reaches_x_d() {
    let _machine = tests::shared();
    let model = Model::gen3();
    let mut data = Data::new(&model);
    let frame = model.end_frame();
    let mut s = tests::start(
        "tmove",
        &Extra {
            plant: args(&["--frictionless"]),
            ..Default::default()
        },
    );
    s.wait_running(tests::STARTUP).unwrap();
    let pose = |q: &[f64], d: &mut Data| {
        forward_kinematics(&model, d, &JointVector::from_column_slice(q));
        frame_placement(&model, d, frame)
    };
    let x0 = pose(&s.truth().theta[..N], &mut data);
    let p_d = x0.translation.vector + nalgebra::Vector3::new(0.04, 0.03, -0.05);
    let r = x0.rotation.quaternion();
    assert_eq!(
        s.send_setpoint(
            Setpoint::pose([p_d.x, p_d.y, p_d.z], [r.w, r.i, r.j, r.k]).unwrap(),
            tests::ANSWER
        )
        .unwrap(),
        SetpointAnswer::Accepted
    );
    s.advance(6.0).unwrap();
    let t = s.truth();
    // The controller closes the loop on the motor-side position q_s = θ
    // (what it measures); the link sags from it by Ks⁻¹ τ_J, which the
    // task law (2.1') does not compensate. Both are printed.
    let x_theta = pose(&t.theta[..N], &mut data);
    let x_link = pose(&t.q[..N], &mut data);
    let e_p = (x_theta.translation.vector - p_d).norm();
    let e_r = (x_theta.rotation * x0.rotation.inverse()).angle();
    let e_link = (x_link.translation.vector - p_d).norm();
    println!(
        "task move: |FK(θ) - x_d| = {e_p:.3e} m, {e_r:.3e} rad; link-side |FK(q) - x_d| = {e_link:.3e} m"
    );
    assert!(e_p <= 1e-3, "position error {e_p} m");
    assert!(e_r <= 0.01, "orientation error {e_r} rad");
    s.into_processes().stop_and_check_clean();
}

#[test]
// Long because it is one system run checked step by step: each check
// reads the state the previous step left, and a system per check would
// multiply the test's time.
fn push_deflects_and_the_arm_returns() {
    let _machine = tests::shared();
    let model = Model::gen3();
    let mut data = Data::new(&model);
    let frame = model.end_frame();
    let mut s = tests::start(
        "push",
        &Extra {
            plant: args(&["--frictionless"]),
            ..Default::default()
        },
    );
    s.wait_running(tests::STARTUP).unwrap();
    let tip = |q: &[f64], d: &mut Data| {
        forward_kinematics(&model, d, &JointVector::from_column_slice(q));
        frame_placement(&model, d, frame).translation.vector
    };
    // Hold the current pose in task space, then push 10 N along y for 1.5 s.
    let x0 = {
        forward_kinematics(
            &model,
            &mut data,
            &JointVector::from_column_slice(&s.truth().theta[..N]),
        );
        frame_placement(&model, &data, frame)
    };
    let r = x0.rotation.quaternion();
    let p = x0.translation.vector;
    assert_eq!(
        s.send_setpoint(
            Setpoint::pose([p.x, p.y, p.z], [r.w, r.i, r.j, r.k]).unwrap(),
            tests::ANSWER
        )
        .unwrap(),
        SetpointAnswer::Accepted
    );
    s.advance(1.0).unwrap();
    let before = tip(&s.truth().q[..N], &mut data);
    // `pliant push` runs as its own process while the loop goes on (in
    // lockstep faster than real time): follow every truth sample meanwhile
    // and take the simulated time the external torque first shows as the
    // start of the push, so the measurement below falls inside it whatever
    // the machine's load.
    let push_args = args(&[
        "push",
        "--ns",
        &s.processes.ns.ns,
        "--iceoryx2-prefix",
        &s.processes.ns.prefix,
        "--frame",
        "end_effector_link",
        "--force",
        "0,10,0",
        "--duration",
        "1.5",
    ]);
    let mut push = tests::ChildGuard::spawn(
        "push",
        &tests::bin("pliant"),
        &push_args,
        s.processes.dir.path(),
    );
    let mut applied_at: Option<f64> = None;
    let hang = std::time::Instant::now() + std::time::Duration::from_secs(60);
    loop {
        s.advance_with(0.001, |t| {
            if applied_at.is_none() && t.tau_ext[..N].iter().any(|v| *v != 0.0) {
                applied_at = Some(t.device_time_ns as f64 * 1e-9);
            }
        })
        .unwrap();
        if applied_at.is_some() {
            break;
        }
        if let Some(st) = push.try_wait() {
            assert!(
                st.success() && applied_at.is_some(),
                "pliant push ({st}): {}",
                push.stderr_text()
            );
        }
        assert!(std::time::Instant::now() < hang, "the push never acted");
    }
    let t_push = applied_at.expect("seen");
    // 1.4 s into the 1.5 s push.
    let left = t_push + 1.4 - s.t();
    assert!(left > 0.0, "the push was seen {:.3} s late", -left);
    s.advance(left).unwrap();
    let pushed = tip(&s.truth().q[..N], &mut data);
    let st = push
        .wait_timeout(std::time::Duration::from_secs(60))
        .expect("pliant push exits");
    assert!(st.success(), "pliant push ({st}): {}", push.stderr_text());
    let dy = pushed.y - before.y;
    let k = 10.0 / dy;
    println!("push: deflection {dy:.4} m, apparent stiffness {k:.1} N/m (configured 200 N/m)");
    assert!(dy > 0.01, "the push did not deflect the arm: {dy} m");
    assert!(
        (k - 200.0).abs() < 40.0,
        "apparent stiffness {k} N/m vs 200"
    );
    s.advance(3.0).unwrap();
    let back = (tip(&s.truth().q[..N], &mut data) - before).norm();
    println!("push: {back:.2e} m from the start 3 s after release");
    assert!(back < 1e-3, "the arm did not return: {back} m");
    s.into_processes().stop_and_check_clean();
}

/// Static motor-side error |θ_n − θ| after a joint step with friction: with
/// the observer within F_s/(K_r K_l K_lp) + sensor noise, and below the
/// error without it.
#[test]
fn friction_observer_bounds_the_static_error() {
    let _machine = tests::shared();
    let model = Model::gen3();
    let plant = PlantParams::gen3();
    let bound = observer_bound(&ControllerConfig::gen3_default(), &model, &plant).unwrap();
    let noise: Vec<f64> = plant
        .joint
        .iter()
        .map(|j| 5.0 * j.position_resolution)
        .collect();
    let mut errors = Vec::new();
    for obs in ["off", "on"] {
        let mut s = tests::start(
            &format!("obs{obs}"),
            &Extra {
                controller: args(&["--friction-observer", obs]),
                ..Default::default()
            },
        );
        s.wait_running(tests::STARTUP).unwrap();
        let q0 = s.truth().q;
        let q_d: Vec<f64> = (0..N)
            .map(|i| q0[i] + if i % 2 == 0 { 0.15 } else { -0.15 })
            .collect();
        assert_eq!(
            s.send_setpoint(Setpoint::joint(&q_d, None).unwrap(), tests::ANSWER)
                .unwrap(),
            SetpointAnswer::Accepted
        );
        s.advance(5.0).unwrap();
        let (t, st) = (s.truth(), s.status());
        let e: Vec<f64> = (0..N).map(|i| (st.q_n[i] - t.theta[i]).abs()).collect();
        println!("observer {obs}: |θ_n - θ| per joint = {e:?}");
        errors.push(e);
        s.into_processes().stop_and_check_clean();
    }
    println!("bound F_s/(Kr Kl Klp) per joint = {bound:?}");
    for i in 0..N {
        assert!(
            errors[1][i] <= bound[i] + noise[i],
            "joint {i}: {} > bound {}",
            errors[1][i],
            bound[i] + noise[i]
        );
    }
    let (off, on) = (
        errors[0].iter().cloned().fold(0.0, f64::max),
        errors[1].iter().cloned().fold(0.0, f64::max),
    );
    assert!(
        on < off,
        "observer on ({on}) not below observer off ({off})"
    );
}

#[test]
fn two_lockstep_runs_are_bit_identical() {
    let _machine = tests::shared();
    let mut logs = Vec::new();
    for run in 0..2 {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("truth.csv");
        let mut s = tests::start(
            &format!("det{run}"),
            &Extra {
                plant: args(&["--seed", "7", "--log", log.to_str().unwrap()]),
                hal: args(&["--cycles", "3000"]),
                ..Default::default()
            },
        );
        // The HAL stops by itself after 3000 cycles; then stop the others.
        let status = s
            .processes
            .child("hal")
            .wait_timeout(std::time::Duration::from_secs(120))
            .expect("hal finishes its cycles");
        assert!(
            status.success(),
            "hal: {}",
            s.processes.child("hal").stderr_text()
        );
        s.into_processes().stop_and_check_clean();
        logs.push(std::fs::read(&log).unwrap());
    }
    let rows = logs[0].iter().filter(|&&b| b == b'\n').count();
    println!("two runs, {rows} log lines each");
    assert!(rows > 3000, "log too short: {rows}");
    assert!(logs[0] == logs[1], "the two lockstep runs differ");
}

#[test]
fn invalid_setpoint_is_refused_and_the_arm_keeps_holding() {
    let _machine = tests::shared();
    let mut s = tests::start("badsp", &Extra::default());
    s.wait_running(tests::STARTUP).unwrap();
    let q0 = s.truth().q;
    // Past joint 2's limit (±2.24 rad): the wire sample is valid, the
    // controller must refuse it.
    let mut q_bad: Vec<f64> = q0[..N].to_vec();
    q_bad[1] = 2.5;
    let before = s.status().setpoints_rejected;
    let answer = s
        .send_setpoint(Setpoint::joint(&q_bad, None).unwrap(), tests::ANSWER)
        .unwrap();
    assert!(
        matches!(&answer, SetpointAnswer::Refused(why) if why.contains("q_d[1] = 2.5")),
        "{answer:?}"
    );
    let mut drift: f64 = 0.0;
    s.advance_with(2.0, |t| {
        drift = drift.max(max_abs_diff(&t.q[..N], &q0[..N]))
    })
    .unwrap();
    assert_eq!(s.status().setpoints_rejected, before + 1);
    println!("after the refused setpoint: drift {drift:.2e} rad");
    assert!(drift <= 1e-3, "the arm moved: {drift}");
    // The CLI refuses it before sending.
    let q_arg = q_bad
        .iter()
        .map(|v| v.to_string())
        .collect::<Vec<_>>()
        .join(",");
    let out = tests::run_with_timeout(
        &tests::bin("pliant"),
        &args(&[
            "set",
            "--ns",
            &s.processes.ns.ns,
            "--iceoryx2-prefix",
            &s.processes.ns.prefix,
            "joint",
            &q_arg,
        ]),
        std::time::Duration::from_secs(60),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("outside its limits"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    s.into_processes().stop_and_check_clean();
}
