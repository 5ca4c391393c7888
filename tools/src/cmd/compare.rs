//! `pliant compare [--robot R] [--laws A,B,...]`: the same scenario under
//! each law on the same seeded plant (tools::compare), a table per law, a
//! summary, and a plot.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use system::TargetArgs;
use tools::compare::{LawResult, PhaseResult, plot, run_law};

/// `pliant compare`.
#[derive(Debug, Args)]
pub struct CompareArgs {
    #[command(flatten)]
    robot: TargetArgs,
    /// The laws to compare, comma-separated (each runs a fresh lockstep
    /// system on the same seeded plant).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "compliant,joint-impedance,cartesian-impedance",
        value_name = "A,B,..."
    )]
    laws: Vec<String>,
    /// Where to write the plot (SVG).
    #[arg(long, default_value = "pliant-compare.svg", value_name = "FILE")]
    plot: PathBuf,
}

/// Run `pliant compare`: exit 0 when every law ran the scenario, 2 otherwise.
pub fn run(a: CompareArgs) -> ExitCode {
    for law in &a.laws {
        if !system::config::LAW_NAMES.contains(&law.as_str()) {
            eprintln!(
                "pliant compare: error: --laws {law:?}: accepted a comma-separated list of {}",
                system::config::LAW_NAMES.join(", ")
            );
            return ExitCode::from(2);
        }
    }
    let prefix = std::env::var("PLIANT_IOX2_PREFIX")
        .unwrap_or_else(|_| format!("pcmp{}_", std::process::id()));
    let mut robot = a.robot.clone();
    robot.iceoryx2_prefix = Some(prefix);
    let owned = match robot.iceoryx2() {
        Ok(cfg) => wire::ipc::PrefixGuard::new(&cfg),
        Err(e) => {
            eprintln!("pliant compare: error: {e:#}");
            return ExitCode::from(2);
        }
    };
    let mut results = Vec::new();
    for law in &a.laws {
        eprintln!(
            "pliant compare: law {law} (lockstep, robot {})",
            robot.robot
        );
        match run_law(&robot, law) {
            Ok(r) => {
                table(&r);
                results.push(r);
            }
            Err(e) => {
                eprintln!("pliant compare: law {law}: error: {e:#}");
                return ExitCode::from(2);
            }
        }
    }
    drop(owned);
    summary(&results);
    let written = plot(&results).and_then(|svg| Ok(std::fs::write(&a.plot, svg)?));
    if let Err(e) = written {
        eprintln!(
            "pliant compare: cannot write plot {}: {e}",
            a.plot.display()
        );
        return ExitCode::from(2);
    }
    println!("plot: {}", a.plot.display());
    ExitCode::SUCCESS
}

fn max(v: &[f64]) -> f64 {
    v.iter().copied().fold(0.0, f64::max)
}

fn list(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:.2e}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn phase_rows(name: &str, p: &Option<PhaseResult>, joint: bool) {
    match p {
        None => println!("  {name:<11} refused by the law (it takes the other kind of goal)"),
        Some(p) => {
            if joint {
                println!(
                    "  {name:<11} static error per joint [rad]: {}",
                    list(&p.static_joint)
                );
            } else {
                println!(
                    "  {name:<11} static end-frame error [m]: {:.3e}",
                    p.static_pos
                );
            }
            println!(
                "  {:<11} overshoot {:.1} %, settling {:.2} s, |tau_c| peak {:.2} Nm, RMS {:.2} Nm",
                "",
                100.0 * p.overshoot,
                p.settling,
                p.tau_peak,
                p.tau_rms
            );
        }
    }
}

fn table(r: &LawResult) {
    println!("law {}", r.law);
    println!(
        "  hold        max link drift over 1 s: {:.3e} rad",
        r.hold_drift
    );
    phase_rows("joint step", &r.joint_step, true);
    phase_rows("task move", &r.task_move, false);
    println!(
        "  push        apparent stiffness along x {:.1} N/m, configured {:.1} N/m (ratio {:.2})",
        r.k_apparent,
        r.k_configured,
        r.k_apparent / r.k_configured
    );
    println!(
        "  release     end-frame error after release: {:.3e} m",
        r.release_error
    );
    let s = &r.stiction;
    if r.stiction_joint {
        println!(
            "  stiction    static link error per joint [rad]: {}",
            list(&s.static_joint)
        );
    }
    println!(
        "  stiction    static end-frame error {:.3e} m; overshoot {:.1} %, settling {:.2} s, |tau_c| peak {:.2} Nm, RMS {:.2} Nm",
        s.static_pos,
        100.0 * s.overshoot,
        s.settling,
        s.tau_peak,
        s.tau_rms
    );
    match &r.contact {
        None => println!("  contact     not run (the law takes no pose goal)"),
        // Not an error of the run: a law that leaves the arm short of
        // the table (static friction against a soft spring) gives zeros.
        Some(c) if c.impact_peak == 0.0 && c.press_force == 0.0 && c.slide_ripple == 0.0 => {
            println!(
                "  contact     never touched the table: no force in the approach, the press or the slide (press error = the target, {:.3} N)",
                c.press_err
            )
        }
        Some(c) => println!(
            "  contact     impact peak {:.2} N; press {:.3} N, error {:.3} N; slide ripple {:.3} N (smallest {:.3} N); lift off {:.3} N",
            c.impact_peak, c.press_force, c.press_err, c.slide_ripple, c.slide_min, c.lift_force
        ),
    }
    println!(
        "  ({:.1} s simulated in {:.1} s wall)",
        r.times.0, r.times.1
    );
}

fn summary(rs: &[LawResult]) {
    println!();
    println!(
        "{:<20} {:>16} {:>16} {:>12} {:>12} {:>10}",
        "law", "stiction q err", "stiction x err", "k_app/k_cfg", "peak tau", "RMS tau"
    );
    for r in rs {
        let q = if r.stiction_joint {
            format!("{:.3e} rad", max(&r.stiction.static_joint))
        } else {
            "-".into()
        };
        println!(
            "{:<20} {:>16} {:>14.3e} m {:>12.2} {:>9.2} Nm {:>7.2} Nm",
            r.law,
            q,
            r.stiction.static_pos,
            r.k_apparent / r.k_configured,
            r.stiction.tau_peak,
            r.stiction.tau_rms
        );
    }
    println!();
    println!(
        "{:<20} {:>14} {:>16} {:>14}",
        "contact", "impact peak", "press force err", "slide ripple"
    );
    for r in rs {
        match &r.contact {
            Some(c) => println!(
                "{:<20} {:>12.2} N {:>14.3} N {:>12.3} N",
                r.law, c.impact_peak, c.press_err, c.slide_ripple
            ),
            None => println!("{:<20} {:>14} {:>16} {:>14}", r.law, "-", "-", "-"),
        }
    }
    let find = |n: &str| rs.iter().find(|r| r.law == n && r.stiction_joint);
    if let (Some(c), Some(j)) = (find("compliant"), find("joint-impedance")) {
        let (ec, ej) = (max(&c.stiction.static_joint), max(&j.stiction.static_joint));
        println!(
            "static link error against stiction, same K_p: joint-impedance {ej:.3e} rad / compliant {ec:.3e} rad = {:.1}x",
            ej / ec
        );
    }
}
