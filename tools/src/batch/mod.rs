//! `pliant sim batch`: configuration variants × plant seeds, each run a
//! whole lockstep system (sim-plant, hal, controller) of its own, as many
//! at once as `--jobs` says; one CSV per run and a summary.
//!
//! - [`plan`] checks everything before any process starts: every variant
//!   over the package (and `--config`) with every seed, through the loader
//!   a system file goes through ([`system::config::load_str_over`]), the
//!   namespaces and prefixes of every run, the output folder.
//! - [`run`] runs the plan: a run is the scheduled demo scenario of
//!   [`scenario`], run by the scenario engine ([`system::scenario`]), in
//!   namespace `<ns>-<k>` under iceoryx2 prefix `<prefix>r<k>_` (k = the
//!   run's index), so runs never see each other; the prefix is given back
//!   when the run ends, however it ends.
//! - In lockstep with scheduled inputs a run is deterministic: the same
//!   variant and seed give the same CSV, bit for bit. Not covered: a HAL
//!   that gave up waiting for the controller (its lockstep answer timeout,
//!   10 s in these runs) held the previous current for a period; the run's
//!   `hal_misses` counts those periods (0 = reproducible).

pub mod scenario;
pub mod variant;

use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use model::Model;
use wire::service::Namespace;

use system::TargetArgs;
use system::config::SystemConfig;
use system::scenario::{Metric, Reader, Scenario, Target};
use variant::Variant;

pub use system::scenario::MAX_ATTEMPTS;

/// What `pliant sim batch` was asked for.
#[derive(Debug, Clone)]
pub struct BatchOptions {
    /// Robot, base namespace, iceoryx2 settings (the prefix as a base).
    pub robot: TargetArgs,
    /// System file every variant goes over (over the package).
    pub config: Option<PathBuf>,
    /// The variants (checked: names unique, at least one).
    pub variants: Vec<Variant>,
    /// Plant seeds (`plant.seed`), each run for every variant.
    pub seeds: Vec<u64>,
    /// Runs at once (>= 1).
    pub jobs: usize,
    /// Output folder.
    pub out: PathBuf,
}

/// One run of the plan.
#[derive(Debug, Clone)]
pub struct Run {
    /// Index in the plan (names its namespace and prefix).
    pub index: usize,
    /// Variant name.
    pub variant: String,
    /// Plant seed.
    pub seed: u64,
    /// The whole configuration, validated.
    pub system: SystemConfig,
    /// Its namespace and prefix.
    pub robot: TargetArgs,
    /// Its CSV.
    pub csv: PathBuf,
    /// Its processes' output.
    pub log: PathBuf,
}

/// A checked batch.
pub struct Plan {
    /// The runs, variant-major.
    pub runs: Vec<Run>,
    /// Runs at once.
    pub jobs: usize,
    /// Output folder (created).
    pub out: PathBuf,
    model: Model,
    scenario: Scenario,
}

/// What one run gave.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RunResult {
    /// Variant name.
    pub variant: String,
    /// Plant seed.
    pub seed: u64,
    /// The figures (empty when the run failed).
    pub metrics: Vec<Metric>,
    /// Why the run failed, if it did.
    pub error: Option<String>,
    /// Simulated time, s.
    pub sim_s: f64,
    /// Wall-clock time of the run (start to stop), s.
    pub wall_s: f64,
    /// Control periods simulated per wall-clock second.
    pub cycles_per_s: f64,
    /// Periods the HAL held the previous current (controller late); 0 =
    /// bit-reproducible.
    pub hal_misses: u64,
    /// Times the run was started: a run whose samples the batch lost
    /// ([`system::scenario::SamplesLost`]) is run again, up to [`MAX_ATTEMPTS`].
    pub attempts: u32,
    /// The run's CSV.
    pub csv: PathBuf,
}

impl RunResult {
    /// No error, every metric within its bounds.
    pub fn ok(&self) -> bool {
        self.error.is_none() && self.metrics.iter().all(Metric::ok)
    }

    /// Names of the metrics that missed their bounds.
    pub fn missed(&self) -> Vec<&'static str> {
        self.metrics
            .iter()
            .filter(|m| !m.ok())
            .map(|m| m.name)
            .collect()
    }
}

/// Checks `opts` whole; nothing is started. Errors name the flag, the value
/// and what is accepted.
pub fn plan(opts: &BatchOptions) -> Result<Plan> {
    if opts.jobs == 0 {
        bail!("--jobs 0: accepted 1 or more runs at once");
    }
    if opts.variants.is_empty() || opts.seeds.is_empty() {
        bail!("a batch needs at least one variant and one seed");
    }
    let pkg = opts.robot.package()?;
    let model = system::config::package_model(&pkg)?;
    let mut base = match &opts.config {
        Some(p) => {
            system::config::load_file_for(p, &pkg).map_err(|e| anyhow::anyhow!("--config: {e}"))?
        }
        None => system::config::package_config(&pkg, &model)?,
    };
    // The demo's phases measure the answer to a step: goals go to the law
    // as steps (a variant may still turn the trajectory on).
    base.controller.trajectory.enabled = false;
    let scenario = scenario::scenario(&model, &pkg.robot.home, &pkg.demo)?;
    let ns_base = opts.robot.namespace()?;
    let prefix_base = opts
        .robot
        .iceoryx2_prefix
        .clone()
        .unwrap_or_else(|| format!("pbatch{}_", std::process::id()));
    let mut runs = Vec::new();
    for v in &opts.variants {
        for &seed in &opts.seeds {
            let mut doc = v.overrides.clone();
            let plant = doc
                .entry("plant")
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            if let toml::Value::Table(t) = plant {
                t.insert("seed".into(), toml::Value::Integer(seed as i64));
            }
            let text = toml::to_string(&doc)?;
            let system = system::config::load_str_over(&text, "", &model, &base).map_err(|e| {
                anyhow::anyhow!(
                    "--variant {}:{} (seed {seed}): {}",
                    v.name,
                    v.assignments.join(","),
                    e.message
                )
            })?;
            let index = runs.len();
            let ns = format!("{}-{index}", ns_base.as_str());
            Namespace::new(&ns).map_err(|e| {
                anyhow::anyhow!(
                    "--ns {}: run {index}'s namespace {ns:?}: {e}",
                    ns_base.as_str()
                )
            })?;
            let robot = TargetArgs {
                robot: opts.robot.robot.clone(),
                ns: Some(ns),
                iceoryx2_config: opts.robot.iceoryx2_config.clone(),
                iceoryx2_prefix: Some(format!("{prefix_base}r{index}_")),
            };
            robot.iceoryx2().with_context(|| {
                format!("--iceoryx2-prefix {prefix_base}: run {index}'s prefix")
            })?;
            let stem = format!("{}-seed{seed}", v.name);
            runs.push(Run {
                index,
                variant: v.name.clone(),
                seed,
                system,
                robot,
                csv: opts.out.join(format!("{stem}.csv")),
                log: opts.out.join(format!("{stem}.log")),
            });
        }
    }
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("--out {}: cannot create the folder", opts.out.display()))?;
    Ok(Plan {
        jobs: opts.jobs.min(runs.len()),
        runs,
        out: opts.out.clone(),
        model,
        scenario,
    })
}

/// Runs every run of `plan`, `plan.jobs` at once, each in a thread driving
/// its own system; `done` is told of each run as it ends. Results in plan
/// order.
pub fn run(plan: &Plan, done: impl Fn(&RunResult) + Sync) -> Vec<RunResult> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<RunResult>>> = Mutex::new(vec![None; plan.runs.len()]);
    std::thread::scope(|s| {
        for _ in 0..plan.jobs {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(r) = plan.runs.get(i) else { break };
                    let result = run_one(plan, r);
                    done(&result);
                    results.lock().expect("no run panicked")[i] = Some(result);
                }
            });
        }
    });
    results
        .into_inner()
        .expect("no run panicked")
        .into_iter()
        .map(|r| r.expect("every run ran"))
        .collect()
}

fn run_one(plan: &Plan, r: &Run) -> RunResult {
    let wall = Instant::now();
    let mut result = RunResult {
        variant: r.variant.clone(),
        seed: r.seed,
        metrics: Vec::new(),
        error: None,
        sim_s: 0.0,
        wall_s: 0.0,
        cycles_per_s: 0.0,
        hal_misses: 0,
        attempts: 0,
        csv: r.csv.clone(),
    };
    let outcome = (|| -> Result<()> {
        let target = Target {
            robot: &r.robot,
            system: &r.system,
            output: Some(r.log.clone()),
            hal: system::HalChoice::Sim,
            fifo: None,
            mlock: false,
        };
        let out =
            system::scenario::run(&plan.model, &plan.scenario, &target, &mut result.attempts)?;
        result.wall_s = out.wall_s;
        result.sim_s = out.sim_s;
        result.hal_misses = out.hal_misses;
        // Over the whole wall time, a repeated attempt's included.
        result.cycles_per_s = out.log.truth.len() as f64 / result.wall_s;
        let reader = Reader::new(&plan.model, &r.system, &out);
        result.metrics = scenario::in_column_order(plan.scenario.measure(&reader)?);
        std::fs::write(&r.csv, scenario::trace_csv(&reader))
            .with_context(|| format!("cannot write {}", r.csv.display()))?;
        Ok(())
    })();
    if result.wall_s == 0.0 {
        result.wall_s = wall.elapsed().as_secs_f64();
    }
    if let Err(e) = outcome {
        result.error = Some(format!("{e:#} (process output: {})", r.log.display()));
    }
    result
}

/// The summary as CSV: `variant,seed`, each metric as `<name>_<unit>`
/// (`<name>` for a ratio), then `ok` (true/false), `missed` (the metrics
/// that missed, `;`-separated, or the error), `sim_s`, `wall_s`,
/// `cycles_per_s`, `hal_misses`, `attempts`, `csv`.
pub fn summary_csv(results: &[RunResult]) -> String {
    let mut s = String::from("variant,seed");
    for (name, unit, _) in scenario::METRICS {
        s.push(',');
        s.push_str(&column(name, unit));
    }
    s.push_str(",ok,missed,sim_s,wall_s,cycles_per_s,hal_misses,attempts,csv\n");
    for r in results {
        s.push_str(&format!("{},{}", r.variant, r.seed));
        for (name, _, _) in scenario::METRICS {
            match r.metrics.iter().find(|m| m.name == name) {
                Some(m) => s.push_str(&format!(",{:e}", m.value)),
                None => s.push(','),
            }
        }
        let missed = match &r.error {
            Some(e) => format!("error: {e}").replace([',', '\n'], ";"),
            None => r.missed().join(";"),
        };
        s.push_str(&format!(
            ",{},{missed},{:.3},{:.3},{:.0},{},{},{}\n",
            r.ok(),
            r.sim_s,
            r.wall_s,
            r.cycles_per_s,
            r.hal_misses,
            r.attempts,
            r.csv
                .file_name()
                .map(|f| f.to_string_lossy())
                .unwrap_or_default()
        ));
    }
    s
}

/// Column name of a metric: `<name>_<unit>`, or `<name>` for a ratio.
pub fn column(name: &str, unit: &str) -> String {
    if unit.is_empty() {
        name.to_string()
    } else {
        format!("{name}_{unit}")
    }
}
