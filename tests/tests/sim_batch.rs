//! `pliant sim batch` as a user runs it (issue 18, item 3): variants ×
//! seeds, each run a whole lockstep system of its own, two at once. A
//! stiffer task gain K_tp gives a smaller push displacement; the same
//! variant and seed give the same CSV bit for bit (the inputs are
//! schedules at fixed device times), different seeds do not (the seed
//! reaches the plant); bad input is refused with exit 2 before anything
//! starts; nothing is left in /dev/shm or /tmp/iceoryx2.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use tests::{ChildGuard, TestNamespace, bin, run_with_timeout};

/// summary.csv as rows of column → value.
fn summary(dir: &Path) -> Vec<BTreeMap<String, String>> {
    let text = std::fs::read_to_string(dir.join("summary.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    lines
        .map(|l| {
            head.iter()
                .cloned()
                .zip(l.split(',').map(str::to_string))
                .collect()
        })
        .collect()
}

fn row<'a>(
    rows: &'a [BTreeMap<String, String>],
    variant: &str,
    seed: u64,
) -> &'a BTreeMap<String, String> {
    rows.iter()
        .find(|r| r["variant"] == variant && r["seed"] == seed.to_string())
        .unwrap_or_else(|| panic!("no summary row {variant} seed {seed}: {rows:?}"))
}

#[test]
fn a_batch_sweeps_variants_and_seeds_reproducibly() {
    let _machine = tests::shared();
    let ns = TestNamespace::new("batch");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let soft = "soft:ktp=[100,100,100,100,100,100]";
    let stiff = "stiff:ktp=[400,400,400,100,100,100]";
    // The same configuration under another name: another run, another
    // namespace and prefix, maybe at the same time as `stiff`.
    let again = "again:ktp=[400,400,400,100,100,100]";
    let mut argv = tests::args(&["sim", "batch", "--jobs", "2", "--seeds", "2"]);
    for v in [soft, stiff, again] {
        argv.extend(tests::args(&["--variant", v]));
    }
    argv.extend(tests::args(&["--out", out.to_str().unwrap()]));
    argv.extend(ns.process_args());
    let mut run = ChildGuard::spawn("batch", &bin("pliant"), &argv, dir.path());
    let status = run.wait_timeout(Duration::from_secs(600));
    let (stdout, stderr) = (run.stdout_text(), run.stderr_text());
    assert!(
        status.is_some(),
        "pliant sim batch did not end in 600 s:\n{stderr}"
    );
    assert_eq!(status.unwrap().code(), Some(0), "{stdout}\n{stderr}");
    println!("{stdout}");

    let rows = summary(&out);
    assert_eq!(rows.len(), 6, "{rows:?}");
    for v in ["soft", "stiff", "again"] {
        for seed in [0, 1] {
            assert!(
                out.join(format!("{v}-seed{seed}.csv")).is_file(),
                "{v}-seed{seed}.csv"
            );
            assert!(
                stdout
                    .lines()
                    .any(|l| l.split_whitespace().take(2).eq([v, &seed.to_string()])),
                "no table row {v} {seed}:\n{stdout}"
            );
            assert_eq!(row(&rows, v, seed)["ok"], "true", "{rows:?}");
        }
    }
    let header = std::fs::read_to_string(out.join("soft-seed0.csv")).unwrap();
    let header = header.lines().next().unwrap();
    assert!(
        header.starts_with("t_s,q_1_rad,")
            && header.contains(",q_d_1_rad,")
            && header.ends_with(",tau_c_7_Nm"),
        "{header}"
    );

    // Four times K_tp,x: about a quarter of the push displacement.
    for seed in [0, 1] {
        let dx = |v| row(&rows, v, seed)["push_dx_m"].parse::<f64>().unwrap();
        assert!(
            dx("stiff") < 0.5 * dx("soft"),
            "seed {seed}: push_dx stiff {} m, soft {} m",
            dx("stiff"),
            dx("soft")
        );
    }

    let csv = |name: &str| std::fs::read(out.join(name)).unwrap();
    for seed in [0, 1] {
        let misses = |v| row(&rows, v, seed)["hal_misses"].clone();
        // A HAL that gave up waiting for its controller (an overloaded
        // machine) held a current once: that run is not reproducible.
        if misses("stiff") == "0" && misses("again") == "0" {
            assert!(
                csv(&format!("stiff-seed{seed}.csv")) == csv(&format!("again-seed{seed}.csv")),
                "seed {seed}: the same configuration gave different runs"
            );
        } else {
            eprintln!("seed {seed}: HAL misses, identity not checked: {rows:?}");
        }
    }
    assert!(
        csv("stiff-seed0.csv") != csv("stiff-seed1.csv"),
        "seeds 0 and 1 gave the same run: the seed does not reach the plant"
    );
    drop(run);
    ns.assert_clean();
}

#[test]
fn bad_input_is_refused_before_anything_starts() {
    let _machine = tests::shared();
    let ns = TestNamespace::new("batchbad");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    for (bad, says) in [
        (&["--variant", "x:no_such_key=1"][..], "no_such_key"),
        (&["--variant", "x:kp=-5"], "accepted"),
        (
            &["--variant", "x:kp=1", "--variant", "x:kp=2"],
            "given twice",
        ),
        (&["--variant", "x:plant.seed=4"], "--seeds"),
        (&["--seeds", "0"], "--seeds 0"),
        (&["--jobs", "0"], "--jobs 0"),
    ] {
        let mut argv = tests::args(&["sim", "batch", "--out", out.to_str().unwrap()]);
        argv.extend(tests::args(bad));
        argv.extend(ns.process_args());
        let o = run_with_timeout(&bin("pliant"), &argv, Duration::from_secs(60));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {err}");
        assert!(
            err.contains(says) && err.contains("nothing was started"),
            "{bad:?}: {err}"
        );
        assert!(!out.exists(), "{bad:?} made the output folder");
    }
    assert!(
        !ns.assert_clean(),
        "a refused batch created iceoryx2 files under {}",
        ns.prefix
    );
}
