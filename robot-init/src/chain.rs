//! The URDF read and the chain chosen: the end frame, the joints locked
//! (given, or off the chain to the end frame) and the driven model.

use std::path::Path;

use anyhow::{Context, Result, bail};
use model::Model;

use crate::{InitOptions, names, package_name};

/// The URDF as read.
pub(crate) struct Source {
    /// The file's name, for the package folder.
    pub urdf_name: String,
    /// Its text.
    pub text: String,
    /// Its path as given, for messages.
    pub file: String,
}

impl Source {
    pub(crate) fn read(urdf: &Path) -> Result<Self> {
        let urdf_name = urdf
            .file_name()
            .and_then(|f| f.to_str())
            .map(str::to_string)
            .with_context(|| format!("{}: not a file name", urdf.display()))?;
        let text = std::fs::read_to_string(urdf)
            .with_context(|| format!("{}: cannot read the URDF", urdf.display()))?;
        Ok(Self {
            urdf_name,
            text,
            file: urdf.display().to_string(),
        })
    }
}

/// The arm to drive.
pub(crate) struct Arm {
    /// The model with the locked joints held, its end frame set.
    pub model: Model,
    pub end_frame: String,
    /// (joint, value rad or m, why).
    pub locked: Vec<(String, f64, &'static str)>,
    /// The package name.
    pub name: String,
}

impl Arm {
    pub(crate) fn of(src: &Source, opts: &InitOptions) -> Result<Self> {
        let (text, file) = (&src.text, &src.file);
        let full = Model::from_urdf_str(text).map_err(|e| anyhow::anyhow!("{file}: {e}"))?;
        if full.nq() == 0 {
            bail!(
                "{file}: the URDF has no movable joint: accepted at least one revolute, continuous or prismatic joint"
            );
        }
        // Which joints drive the end frame: those on its support chain. Others
        // (fingers, a second branch) are locked; a branching tree without an
        // end frame has no answer to "which chain", so it is refused.
        let end_frame = match &opts.end_frame {
            Some(f) => {
                full.frame_id(f)
                    .map_err(|e| anyhow::anyhow!("--end-frame {f:?}: {e}"))?;
                f.clone()
            }
            None => {
                if let Some(at) = full.branch() {
                    bail!(
                        "{file}: the moving joints branch below link '{at}' and no end frame is named: accepted --end-frame LINK (the task frame; joints off its chain are then locked) or --lock JOINT=VALUE for the other branches"
                    );
                }
                full.frames()[full.end_frame().0].name.clone()
            }
        };
        let mut locked: Vec<(String, f64, &'static str)> = Vec::new();
        for (name, value) in &opts.lock {
            let Some(i) = full.joint_index(name) else {
                bail!(
                    "--lock {name}={value}: the URDF has no movable joint '{name}': accepted one of {}",
                    names(&full).join(", ")
                );
            };
            let j = &full.joints()[i];
            if !(value.is_finite() && *value >= j.lower && *value <= j.upper) {
                bail!(
                    "--lock {name}={value}: accepted {}..={} (the joint's limits)",
                    j.lower,
                    j.upper
                );
            }
            locked.push((name.clone(), *value, "given with --lock"));
        }
        let frame = full.frame_id(&end_frame)?;
        let chain = full.support(full.frames()[frame.0].body);
        for (i, j) in full.joints().iter().enumerate() {
            if !chain.contains(&i) && !locked.iter().any(|(n, _, _)| *n == j.name) {
                let v = 0.0_f64.clamp(j.lower, j.upper);
                locked.push((j.name.clone(), v, "not on the chain to the end frame"));
            }
        }
        let lock_list: Vec<(String, f64)> =
            locked.iter().map(|(n, v, _)| (n.clone(), *v)).collect();
        let mut model = Model::from_urdf_str_locked(text, &lock_list)
            .map_err(|e| anyhow::anyhow!("{file}: {e}"))?;
        if model.nq() == 0 {
            bail!(
                "{file}: no joint is left to drive once {} are locked: accepted at least one",
                lock_list
                    .iter()
                    .map(|(n, _)| n.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        if model.nq() > wire::MAX_JOINTS {
            bail!(
                "{file}: {} driven joints: accepted 1..={} (wire::MAX_JOINTS)",
                model.nq(),
                wire::MAX_JOINTS
            );
        }
        model.set_end_frame(&end_frame)?;
        for j in model.joints() {
            if j.effort.is_nan() || j.effort <= 0.0 {
                bail!(
                    "{file}: joint '{}' has limit effort = {} Nm: accepted > 0 (robot init derives stiffness, gains and friction from it)",
                    j.name,
                    j.effort
                );
            }
        }
        let name = match &opts.name {
            Some(n) => n.clone(),
            None => package_name(model.name()),
        };
        Ok(Self {
            model,
            end_frame,
            locked,
            name,
        })
    }
}
