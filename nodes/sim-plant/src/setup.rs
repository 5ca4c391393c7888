//! The plant from the command line: model, parameters, start pose and the
//! log buffer, validated before any IPC is opened.

use anyhow::{Context, bail};
use model::Model;
use node::CommonArgs;
use sim_plant::{Plant, PlantParams};
use wire::Wrench;
use wire::schedule::Schedule;

use crate::Cli;
use crate::log;

/// What the loop starts from: a plant at rest, braked, and the log buffer.
pub struct Setup {
    pub(crate) plant: Plant,
    pub(crate) log: Option<log::TrueStateLog>,
    /// Wrenches taken at given device times (`--wrenches`; empty without).
    pub(crate) wrenches: Schedule<Wrench>,
}

/// Build the plant from the options, validated before any IPC is opened.
pub(crate) fn setup(cli: &Cli) -> anyhow::Result<Setup> {
    let pkg = cli.common.target.package()?;
    let model = match &cli.urdf {
        Some(path) => {
            Model::from_urdf_file(path).with_context(|| format!("--urdf {}", path.display()))?
        }
        None => Model::from_package(&pkg)?,
    };
    // A file is merged over the package's plant (partial tables fill in);
    // for a --urdf model with other joints the package's joints mean
    // nothing, so its file lists every `[[joint]]` in full.
    let mut base =
        PlantParams::for_package(&pkg).with_context(|| format!("{} [plant]", pkg.file))?;
    let package_joints = base.joint.len() == model.nq()
        && base
            .joint
            .iter()
            .zip(model.joints())
            .all(|(p, j)| p.name == j.name);
    if !package_joints {
        base.joint.clear();
    }
    let mut params = match &cli.common.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("--config {}: cannot read", path.display()))?;
            base.merged_with_toml(&text)
                .with_context(|| format!("--config {}", path.display()))?
        }
        None => base,
    };
    if let Some(seed) = cli.seed {
        params.seed = seed;
    }
    params.switches.rigid |= cli.rigid;
    params.switches.frictionless |= cli.frictionless;
    params.switches.no_limits |= cli.no_limits;
    let no_limits = params.switches.no_limits;
    let n = model.nq();
    if n > wire::MAX_JOINTS {
        bail!(
            "the model has {n} joints: accepted 1..={} (wire::MAX_JOINTS)",
            wire::MAX_JOINTS
        );
    }
    let q0 = match &cli.q0 {
        Some(q0) => q0.clone(),
        None if cli.urdf.is_none() => pkg.robot.home.clone(),
        None => vec![0.0; n],
    };
    check_q0(&model, &q0, no_limits)?;
    let mut plant = Plant::new(model, params).context("plant parameters")?;
    plant.reset_at_rest(&q0).context("--q0")?;
    plant.engage_brakes();
    let log = match &cli.log {
        Some(path) => {
            if cli.log_cycles == 0 {
                bail!("--log-cycles = 0: accepted >= 1 (rows of the --log buffer)");
            }
            Some(log::TrueStateLog::new(path.clone(), n, cli.log_cycles))
        }
        None => None,
    };
    let wrenches = match &cli.wrenches {
        Some(path) => wire::schedule::load_wrenches(path).context("--wrenches")?,
        None => Schedule::new(Vec::new()),
    };
    Ok(Setup {
        plant,
        log,
        wrenches,
    })
}

/// --q0 has one finite entry per joint, inside the joint's limits (unless
/// the end stops are off): starting in an end stop would fling the arm.
fn check_q0(model: &Model, q0: &[f64], no_limits: bool) -> anyhow::Result<()> {
    if q0.len() != model.nq() {
        bail!(
            "--q0 has {} entries: the model has {} joints",
            q0.len(),
            model.nq()
        );
    }
    for (i, (q, j)) in q0.iter().zip(model.joints()).enumerate() {
        if !q.is_finite() {
            bail!("--q0[{i}] ({}) = {q} rad: accepted finite", j.name);
        }
        if !no_limits && (*q < j.lower || *q > j.upper) {
            bail!(
                "--q0[{i}] ({}) = {q} rad: accepted {}..={} rad (the joint limits; --no-limits lifts them)",
                j.name,
                j.lower,
                j.upper
            );
        }
    }
    Ok(())
}

/// The start line: what runs, for which robot, in which mode.
pub(crate) fn start_line(
    common: &CommonArgs,
    plant: &Plant,
    log: Option<&log::TrueStateLog>,
) -> String {
    let p = plant.params();
    let sw = p.switches;
    let mut switches = String::new();
    for (on, name) in [
        (sw.rigid, " rigid"),
        (sw.frictionless, " frictionless"),
        (sw.no_rotor_inertia, " no-rotor-inertia"),
        (sw.no_limits, " no-limits"),
    ] {
        if on {
            switches.push_str(name);
        }
    }
    format!(
        "sim-plant: robot {}, {} joints, timing {}{}, period {} s x {} substeps, seed {}, switches:{}, scene: {} obstacles, {} contact spheres, log {}; brakes engaged until the first command",
        common
            .target
            .namespace()
            .map(|n| n.as_str().to_string())
            .unwrap_or_else(|_| common.target.robot.clone()),
        plant.nq(),
        common.timing.as_str(),
        if common.busy_poll { " (busy-poll)" } else { "" },
        p.control_period,
        p.substeps,
        p.seed,
        if switches.is_empty() {
            " none"
        } else {
            &switches
        },
        p.scene.obstacle.len(),
        p.contact_sphere.len(),
        log.map_or("off".to_string(), |l| format!(
            "{} ({} rows)",
            l.path().display(),
            l.capacity()
        )),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn q0_outside_a_limit_is_refused_by_name() {
        let m = Model::gen3();
        let home = robots::Package::gen3().robot.home;
        let mut q0 = home.clone();
        q0[1] = 3.0;
        let e = check_q0(&m, &q0, false).unwrap_err().to_string();
        assert!(e.contains("--q0[1]") && e.contains("3 rad"), "{e}");
        assert!(check_q0(&m, &q0, true).is_ok());
        assert!(check_q0(&m, &home, false).is_ok());
        assert!(check_q0(&m, &[0.0; 6], false).is_err());
    }
}
