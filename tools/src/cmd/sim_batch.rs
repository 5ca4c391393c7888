//! `pliant sim batch`: the way to sweep gains. Arguments, the table, the
//! files; the logic is in [`tools::batch`].

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use system::TargetArgs;
use tools::batch::scenario::METRICS;
use tools::batch::{self, BatchOptions, RunResult, column, variant};

/// `pliant sim batch` arguments.
#[derive(Debug, Args)]
#[command(after_long_help = after_help())]
pub struct BatchArgs {
    #[command(flatten)]
    robot: TargetArgs,
    /// System configuration file (tables `[controller]`, `[plant]`, `[hal]`,
    /// partial) that every variant goes over, over the robot package's.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Plant seeds 0..N-1 (`plant.seed`: the sensor-noise RNG), each run
    /// under every variant.
    #[arg(long, value_name = "N", conflicts_with = "seed")]
    seeds: Option<u64>,
    /// Plant seeds, comma-separated (default: 0).
    #[arg(long, value_name = "LIST")]
    seed: Option<String>,
    /// A configuration variant: a name (letters, digits, _ and -; it names
    /// the files), then KEY=VALUE overrides, comma-separated. KEY as
    /// `pliant set gains` takes it (kp, gains.kd, null_space.stiffness...,
    /// `controller.` optional) or plant.KEY / hal.KEY; VALUE a TOML value
    /// in the key's unit (kp Nm/rad, ktp N/m and Nm/rad, kl 1/s...).
    /// Repeatable; a name alone is the configuration unchanged; none at all
    /// is one variant, `default`.
    #[arg(long = "variant", value_name = "NAME:KEY=VALUE[,KEY=VALUE...]")]
    variants: Vec<String>,
    /// Runs at once, each a three-process system (default: the number of CPUs).
    #[arg(long, value_name = "J")]
    jobs: Option<usize>,
    /// Folder for `<variant>-seed<k>.csv` (one per run), its `.log` (the
    /// processes' output) and `summary.csv` / `summary.json`.
    #[arg(long, default_value = "pliant-batch", value_name = "DIR")]
    out: PathBuf,
}

fn after_help() -> String {
    let mut s = String::from(
        "Each run: sim-plant, hal and controller in lockstep, in namespace <ns>-<k> under an \
         iceoryx2 prefix of its own, through the demo's phases with inputs at fixed simulated \
         times (hold 0-2.2 s, joint step at 2.2 s, task move at 6.2 s, push along x at 10.2 s \
         for 2 s, observer step at 17.2 s, end at 21.2 s): the same variant and seed give the \
         same CSV bit for bit.\n\nSummary columns (one row per run; the bounds are the demo's, \
         from the variant's gains and the plant):\n",
    );
    for (name, unit, what) in METRICS {
        s.push_str(&format!("  {:<18} {what}\n", column(name, unit)));
    }
    s.push_str(
        "  ok                 every metric within its bounds\n  \
         sim_s / wall_s     simulated / wall-clock seconds of the run\n  \
         cycles_per_s       control periods simulated per wall-clock second\n  \
         hal_misses         periods the HAL gave up waiting for the controller (0: reproducible)\n  \
         attempts           starts of the run: one whose samples the batch read too slowly is run again (up to 3)\n\n\
         Run CSV columns: t_s (simulated time), q_<i>_rad (true link positions), q_d_<i>_rad \
         (joint goal, NaN: none or a pose goal), tau_c_<i>_Nm (commanded torque), every 5 ms.\n\n\
         Exit status: 0 every run met every bound, 1 some run missed one (or failed), 2 bad \
         arguments or configuration (nothing started).",
    );
    s
}

/// Run `pliant sim batch`.
pub fn run(a: BatchArgs) -> ExitCode {
    let opts = match options(&a) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("pliant sim batch: error: {e:#}; nothing was started");
            return ExitCode::from(2);
        }
    };
    let plan = match batch::plan(&opts) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("pliant sim batch: error: {e:#}; nothing was started");
            return ExitCode::from(2);
        }
    };
    eprintln!(
        "pliant sim batch: {} runs ({} variants x {} seeds), {} at once, into {}",
        plan.runs.len(),
        opts.variants.len(),
        opts.seeds.len(),
        plan.jobs,
        plan.out.display()
    );
    let results = batch::run(&plan, |r| {
        eprintln!(
            "pliant sim batch: {}-seed{} {} ({:.1} s wall)",
            r.variant,
            r.seed,
            match &r.error {
                Some(e) => format!("failed: {e}"),
                None if r.ok() => "ok".into(),
                None => format!("missed {}", r.missed().join(", ")),
            },
            r.wall_s
        );
    });
    print_table(&results);
    let written = (|| -> anyhow::Result<()> {
        std::fs::write(plan.out.join("summary.csv"), batch::summary_csv(&results))?;
        std::fs::write(
            plan.out.join("summary.json"),
            serde_json::to_string_pretty(&results)? + "\n",
        )?;
        Ok(())
    })();
    if let Err(e) = written {
        eprintln!("pliant sim batch: cannot write the summary: {e:#}");
        return ExitCode::from(2);
    }
    println!("summary: {}", plan.out.join("summary.csv").display());
    if results.iter().all(RunResult::ok) {
        println!("every run met every bound");
        ExitCode::SUCCESS
    } else {
        println!("some run missed a bound (column missed)");
        ExitCode::from(1)
    }
}

fn options(a: &BatchArgs) -> anyhow::Result<BatchOptions> {
    let variants = variant::check_variants(
        a.variants
            .iter()
            .map(|v| variant::parse_variant(v))
            .collect::<anyhow::Result<Vec<_>>>()?,
    )?;
    let seeds = variant::seeds(a.seeds, a.seed.as_deref())?;
    let jobs = match a.jobs {
        Some(j) => j,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    Ok(BatchOptions {
        robot: a.robot.clone(),
        config: a.config.clone(),
        variants,
        seeds,
        jobs,
        out: a.out.clone(),
    })
}

fn print_table(results: &[RunResult]) {
    let width = results
        .iter()
        .map(|r| r.variant.len())
        .max()
        .unwrap_or(0)
        .max(7);
    let mut head = format!("{:<width$} {:>5}", "variant", "seed");
    for (name, unit, _) in METRICS {
        head.push_str(&format!(" {:>12}", short(&column(name, unit))));
    }
    head.push_str(&format!(
        " {:>4} {:>6} {:>6} {:>9} {:>4} {:>3}  missed",
        "ok", "sim_s", "wall_s", "cycles/s", "miss", "try"
    ));
    println!("{head}");
    for r in results {
        let mut line = format!("{:<width$} {:>5}", r.variant, r.seed);
        for (name, _, _) in METRICS {
            match r.metrics.iter().find(|m| m.name == name) {
                Some(m) => line.push_str(&format!(" {:>12.4e}", m.value)),
                None => line.push_str(&format!(" {:>12}", "-")),
            }
        }
        let missed = match &r.error {
            Some(e) => format!("error: {e}"),
            None => r.missed().join(","),
        };
        line.push_str(&format!(
            " {:>4} {:>6.1} {:>6.1} {:>9.0} {:>4} {:>3}  {missed}",
            if r.ok() { "yes" } else { "NO" },
            r.sim_s,
            r.wall_s,
            r.cycles_per_s,
            r.hal_misses,
            r.attempts
        ));
        println!("{line}");
    }
}

/// A column name fitted to 12 characters for the table (the CSV keeps the
/// whole name).
fn short(c: &str) -> String {
    c.chars().take(12).collect()
}
