//! `pliant demo`: the README's first command.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, ValueEnum};
use system::TargetArgs;
use tools::demo::{self, DemoResult, checks, describe, percentile};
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
    /// The device behind the HAL: `sim` (the plant itself, in lockstep:
    /// the same figures in every run) or `franka-emulated` (with `--robot
    /// panda`: the same plant behind `pliant franka-emulator`, driven
    /// through the franka backend over real sockets, in real time: 24 s of
    /// wall time, figures that differ per run, and no observer-off phases:
    /// see the README).
    #[arg(long, value_enum, default_value_t = system::HalChoice::Sim)]
    hal: system::HalChoice,
    /// SCHED_FIFO priority (1..=99) of the processes of a real-time run
    /// (`--hal franka-emulated`): a 1 kHz loop beside other work on the
    /// machine needs it (without it, two busy CPUs starve the loop into
    /// the robot's communication reflex). Needs CAP_SYS_NICE.
    #[arg(long, value_name = "PRIO", value_parser = clap::value_parser!(u8).range(1..=99))]
    fifo: Option<u8>,
    /// mlockall in the processes of a real-time run: no page fault on the
    /// loop's path while other work on the machine pages.
    #[arg(long)]
    mlock: bool,
}

/// Run the demo; exit 0 only when every check met its bound.
pub fn run(a: DemoArgs) -> ExitCode {
    if a.hal == system::HalChoice::KortexEmulated {
        // Measured: its HAL's clock 0.3 s behind the plant's (the push
        // then lands late), the hold drifting 2.3e-3 rad against 1e-3.
        eprintln!(
            "pliant demo: error: --hal kortex-emulated: not yet supported by the demo (the emulated Kortex arm's clock runs 0.3 s behind the plant's); accepted: sim, franka-emulated"
        );
        return ExitCode::from(2);
    }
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
    match a.hal {
        system::HalChoice::Sim => eprintln!(
            "pliant demo: three processes (sim-plant, hal, controller) in lockstep, robot '{}'",
            a.robot
        ),
        other => eprintln!(
            "pliant demo: sim-plant behind the {} emulator, hal through its backend, controller, in real time, robot '{}' (the scenario's time 0 is 3 s after the plant's start)",
            other
                .to_possible_value()
                .map(|v| v.get_name().to_string())
                .unwrap_or_default(),
            a.robot
        ),
    }
    let r = demo::run(&robot, a.hal, a.fifo, a.mlock);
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

/// The table on stdout (device-time figures only: the same in every run);
/// the loop's wall-clock figures on stderr.
fn report(r: &DemoResult) -> bool {
    println!(
        "{:<11} {:<58} {:>12}     {:>12} {:<4} ok",
        "phase", "measured", "value", "bound", "unit"
    );
    let mut ok = true;
    for m in &r.metrics {
        if m.min.is_none() && m.max.is_none() {
            // A figure without a bound (the impact's peak force, the
            // slide's ripple): shown, judged by nothing.
            println!(
                "{:<11} {:<58} {:>12.4e} {:>3} {:>12} {:<4} -",
                m.phase, m.what, m.value, "", "-", m.unit
            );
        }
        for (op, bound, pass) in checks(m) {
            ok &= pass;
            println!(
                "{:<11} {:<58} {:>12.4e} {:>3} {:>12.4e} {:<4} {}",
                m.phase,
                m.what,
                m.value,
                op,
                bound,
                m.unit,
                if pass { "yes" } else { "NO" }
            );
            if !pass {
                eprintln!("missed: {}", describe(m, op, bound));
            }
        }
    }
    let mut v = r.compute_ns.clone();
    let n = v.len();
    let (p50, p99, max) = (
        percentile(&mut v, 50.0),
        percentile(&mut v, 99.0),
        percentile(&mut v, 100.0),
    );
    eprintln!(
        "loop: {n} control periods, {:.1} s simulated in {:.1} s wall ({:.1}x real time), {} HAL misses{}; controller compute p50 {:.2} µs, p99 {:.2} µs, max {:.2} µs",
        r.sim_time,
        r.wall_time,
        r.sim_time / r.wall_time,
        r.hal_misses,
        if r.hal_misses > 0 {
            " (the controller was late: these figures may differ from another run's)"
        } else {
            ""
        },
        p50 as f64 * 1e-3,
        p99 as f64 * 1e-3,
        max as f64 * 1e-3
    );
    if r.clock_offset_ms != 0.0 {
        eprintln!(
            "clocks: the HAL's {:.0} ms ahead of the plant's (the figures read the plant's truth on the HAL's clock)",
            r.clock_offset_ms
        );
    }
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
        "pliant demo: hold, joint step, observer on/off, task move, push",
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
