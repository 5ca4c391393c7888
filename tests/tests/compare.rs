//! `pliant compare` as a user runs it (issue 15): the Gen3 under each
//! law on the same seeded plant in lockstep prints a table per law and the
//! summary, and writes its plot; the formulation's friction observer leaves
//! a smaller static error against stiction than joint impedance at the
//! same K_p (the claim the comparison is for); the contact table gives
//! each pose law's impact peak, press force error and slide ripple. A law
//! name nobody knows is refused before anything starts.

use std::time::Duration;

use tests::{ChildGuard, args, bin, run_with_timeout};

fn config(prefix: &str) -> wire::iceoryx2::config::Config {
    let mut cfg = wire::ipc::config(None).unwrap();
    wire::ipc::set_prefix(&mut cfg, prefix).unwrap();
    cfg
}

/// The number after `key` on the summary line that starts with `law`.
fn column(out: &str, law: &str, col: usize) -> f64 {
    let line = out
        .lines()
        .find(|l| l.starts_with(law) && l.contains(" rad "))
        .unwrap_or_else(|| panic!("no summary line for {law}:\n{out}"));
    line.split_whitespace().nth(col).unwrap().parse().unwrap()
}

#[test]
fn compare_prints_a_table_per_law_and_writes_its_plot() {
    let _machine = tests::shared();
    let dir = tempfile::tempdir().unwrap();
    // As the README runs it: the plot goes to the working directory.
    let plot = dir.path().join("pliant-compare.svg");
    let prefix = format!("tcmp{}_", std::process::id());
    let argv = args(&["compare"]);
    let mut run = (
        ChildGuard::spawn_env(
            "compare",
            &bin("pliant"),
            &argv,
            dir.path(),
            &[("PLIANT_IOX2_PREFIX", prefix.clone().into())],
        ),
        wire::ipc::PrefixGuard::new(&config(&prefix)),
    );
    let status = run.0.wait_timeout(Duration::from_secs(600));
    let (out, err) = (run.0.stdout_text(), run.0.stderr_text());
    assert!(
        status.is_some(),
        "pliant compare did not end in 600 s:\n{err}"
    );
    assert_eq!(status.unwrap().code(), Some(0), "{out}\n{err}");
    println!("{out}");
    for law in ["compliant", "joint-impedance", "cartesian-impedance"] {
        assert!(
            out.contains(&format!("law {law}\n")),
            "no table for {law}:\n{out}"
        );
    }
    assert!(
        out.contains("static link error against stiction, same K_p"),
        "{out}"
    );
    // The joint-space laws' largest static joint error in the stiction phase.
    let compliant = column(&out, "compliant", 1);
    let joint_impedance = column(&out, "joint-impedance", 1);
    assert!(
        compliant < joint_impedance,
        "the friction observer left {compliant} rad, joint impedance {joint_impedance} rad:\n{out}"
    );
    // The contact table: per law that takes pose goals, the impact's peak,
    // the press's force error and the slide's ripple, N; "-" for the
    // joint-only law.
    let contact = out
        .split("\ncontact ")
        .nth(1)
        .unwrap_or_else(|| panic!("no contact table:\n{out}"));
    assert!(
        contact.starts_with("                impact peak  press force err   slide ripple"),
        "{contact}"
    );
    for law in ["compliant", "cartesian-impedance"] {
        let row = contact
            .lines()
            .find(|l| l.starts_with(law))
            .unwrap_or_else(|| panic!("no contact row for {law}:\n{out}"));
        let v: Vec<f64> = row
            .split_whitespace()
            .filter_map(|w| w.parse().ok())
            .collect();
        assert_eq!(v.len(), 3, "{row}");
        assert!(
            v[0] > 0.0 && v.iter().all(|x| x.is_finite() && *x >= 0.0),
            "{row}"
        );
        // The press's error stays within the force itself.
        assert!(v[1] < 10.0, "{row}");
    }
    let row = contact
        .lines()
        .find(|l| l.starts_with("joint-impedance"))
        .unwrap();
    assert_eq!(
        row.split_whitespace().skip(1).collect::<Vec<_>>(),
        ["-", "-", "-"],
        "{row}"
    );
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(
        svg.contains("<svg") && svg.contains("joint-impedance"),
        "plot"
    );
    assert!(svg.contains("table force"), "the contact panel");
}

#[test]
fn an_unknown_law_is_refused_naming_the_accepted_ones() {
    let _machine = tests::shared();
    let prefix = format!("tlaw{}_", std::process::id());
    let _guard = wire::ipc::PrefixGuard::new(&config(&prefix));
    let out = run_with_timeout(
        &bin("pliant"),
        &args(&[
            "up",
            "--lockstep",
            "--law",
            "pd",
            "--iceoryx2-prefix",
            &prefix,
        ]),
        Duration::from_secs(60),
    );
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("controller.law") && err.contains("\"pd\""),
        "{err}"
    );
    assert!(err.contains("joint-impedance"), "{err}");
    let out = run_with_timeout(
        &bin("pliant"),
        &args(&[
            "compare",
            "--laws",
            "compliant,pd",
            "--iceoryx2-prefix",
            &prefix,
        ]),
        Duration::from_secs(60),
    );
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("--laws \"pd\""));
}
