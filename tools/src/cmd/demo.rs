//! `pliant demo`: the README's first command.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use system::TargetArgs;
use tools::demo::{self, DemoResult, describe, percentile};
use tools::plot::{Panel, Series, color, svg};

/// `pliant demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// The robot: a built-in name (gen3, panda) or a robot package folder.
    #[arg(long, default_value = robots::DEFAULT_ROBOT, value_name = "NAME|DIR")]
    robot: String,
    /// Namespace of the demo's services; default: the robot's name (the
    /// demo runs under an iceoryx2 prefix of its own, so it never meets a
    /// running `pliant up`).
    #[arg(long, value_name = "NAME")]
    ns: Option<String>,
    /// Where to write the plot (SVG).
    #[arg(long, default_value = "pliant-demo.svg", value_name = "FILE")]
    plot: PathBuf,
}

/// Run the demo; exit 0 only when every check met its bound.
pub fn run(a: DemoArgs) -> ExitCode {
    // A prefix of its own: nothing of another run is seen, and what this run
    // creates can be told apart.
    let prefix = std::env::var("PLIANT_IOX2_PREFIX")
        .unwrap_or_else(|_| format!("pdemo{}_", std::process::id()));
    let robot = TargetArgs {
        robot: a.robot.clone(),
        ns: a.ns.clone(),
        iceoryx2_config: None,
        iceoryx2_prefix: Some(prefix),
    };
    // Gives the prefix back (iceoryx2's global segment included) once the
    // demo's processes and nodes are gone, on every way out.
    let owned = match robot.iceoryx2() {
        Ok(cfg) => wire::ipc::PrefixGuard::new(&cfg),
        Err(e) => {
            eprintln!("pliant demo: error: {e:#}");
            return ExitCode::from(2);
        }
    };
    eprintln!(
        "pliant demo: three processes (sim-plant, hal, controller) in lockstep, robot '{}'",
        a.robot
    );
    let r = demo::run(&robot);
    // demo::run stopped its processes and dropped its node.
    drop(owned);
    let r = match r {
        Ok(r) => r,
        Err(e) => {
            eprintln!("pliant demo: error: {e:#}");
            return ExitCode::from(2);
        }
    };
    let ok = report(&r);
    let written = plot(&r).and_then(|svg| Ok(std::fs::write(&a.plot, svg)?));
    if let Err(e) = written {
        eprintln!("pliant demo: cannot write plot {}: {e}", a.plot.display());
        return ExitCode::from(2);
    }
    println!("plot: {}", a.plot.display());
    if ok {
        println!("all phases met their bounds");
        ExitCode::SUCCESS
    } else {
        println!("some phase missed its bound");
        ExitCode::from(1)
    }
}

fn report(r: &DemoResult) -> bool {
    println!(
        "{:<11} {:<58} {:>12}     {:>12} {:<4} ok",
        "phase", "measured", "value", "bound", "unit"
    );
    let mut ok = true;
    for c in &r.checks {
        let pass = c.ok();
        ok &= pass;
        println!(
            "{:<11} {:<58} {:>12.4e} {:>3} {:>12.4e} {:<4} {}",
            c.phase,
            c.what,
            c.value,
            if c.at_most { "<=" } else { ">=" },
            c.bound,
            c.unit,
            if pass { "yes" } else { "NO" }
        );
        if !pass {
            eprintln!("missed: {}", describe(c));
        }
    }
    let mut v = r.compute_ns.clone();
    let n = v.len();
    let (p50, p99, max) = (
        percentile(&mut v, 50.0),
        percentile(&mut v, 99.0),
        percentile(&mut v, 100.0),
    );
    println!(
        "loop: {n} control cycles seen, {:.1} s simulated in {:.1} s wall ({:.1}x real time); controller compute p50 {:.2} µs, p99 {:.2} µs, max {:.2} µs",
        r.sim_time,
        r.wall_time,
        r.sim_time / r.wall_time,
        p50 as f64 * 1e-3,
        p99 as f64 * 1e-3,
        max as f64 * 1e-3
    );
    ok
}

fn plot(r: &DemoResult) -> anyhow::Result<String> {
    let n = r.trace.first().map_or(0, |t| t.q.len());
    let mut pos = Vec::new();
    let mut tau = Vec::new();
    for j in 0..n {
        pos.push(Series {
            label: format!("q_{}", j + 1),
            color: color(j),
            points: r.trace.iter().map(|t| (t.t, t.q[j])).collect(),
            dashed: false,
        });
        pos.push(Series {
            label: format!("q_d_{}", j + 1),
            color: color(j),
            points: r.trace.iter().map(|t| (t.t, t.q_d[j])).collect(),
            dashed: true,
        });
        tau.push(Series {
            label: format!("tau_c_{}", j + 1),
            color: color(j),
            points: r.trace.iter().map(|t| (t.t, t.tau_c[j])).collect(),
            dashed: false,
        });
    }
    svg(
        "pliant demo: hold, joint step, task move, push, observer off/on",
        "simulated time [s]",
        &[
            Panel {
                title: "link positions (solid) and joint setpoints (dashed)".into(),
                y_label: "rad".into(),
                series: pos,
            },
            Panel {
                title: "commanded joint torques".into(),
                y_label: "Nm".into(),
                series: tau,
            },
        ],
        &r.phases,
    )
}
