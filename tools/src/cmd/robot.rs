//! `pliant robot init URDF --out DIR` and `pliant robot list`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Subcommand;
use robot_init::{InitOptions, init, parse_lock};

/// `pliant robot`.
#[derive(Debug, Subcommand)]
pub enum RobotCommand {
    /// Write a robot package (robot.toml, the URDF, SOURCE.md) into DIR from
    /// a serial-chain URDF: stiffness, rotor inertia, friction from the
    /// effort and velocity limits, gains from M(q_home) for 1 Hz joint and
    /// task bandwidths, a searched home pose; each value with its formula in
    /// a comment. Then check it as `pliant up` would (the plant's stability
    /// check included) and print the friction observer's bound per joint.
    /// `pliant demo --robot DIR` runs it.
    Init {
        /// The URDF file (revolute, continuous, prismatic and fixed joints).
        urdf: PathBuf,
        /// The package folder to write (created).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Package name and default namespace (a-z, 0-9, '_', '-'); default:
        /// the URDF's robot name.
        #[arg(long, value_name = "NAME")]
        name: Option<String>,
        /// Task-space frame (a link name); default: the chain's last link.
        /// Required when the moving joints branch (e.g. gripper fingers);
        /// joints off its chain are then locked.
        #[arg(long, value_name = "LINK")]
        end_frame: Option<String>,
        /// Hold JOINT fixed at VALUE (rad or m); repeatable.
        #[arg(long, value_name = "JOINT=VALUE", value_parser = parse_lock)]
        lock: Vec<(String, f64)>,
        /// Home pose, rad, comma-separated, one per driven joint; default:
        /// searched (largest manipulability inside the limits).
        #[arg(
            long,
            value_name = "Q",
            value_delimiter = ',',
            allow_negative_numbers = true
        )]
        home: Option<Vec<f64>>,
        /// Overwrite a robot.toml already in DIR.
        #[arg(long)]
        force: bool,
    },
    /// The built-in robots (`--robot NAME`).
    List,
}

/// Run `pliant robot`.
pub fn run(c: RobotCommand) -> ExitCode {
    match c {
        RobotCommand::List => {
            for b in robots::BUILTIN {
                println!("{:<8} {}", b.name, b.title);
            }
            ExitCode::SUCCESS
        }
        RobotCommand::Init {
            urdf,
            out,
            name,
            end_frame,
            lock,
            home,
            force,
        } => {
            let opts = InitOptions {
                urdf,
                out,
                name,
                end_frame,
                lock,
                home,
                force,
            };
            match init(&opts, |pkg| Ok(system::config::check_package(pkg)?)) {
                Ok(r) => {
                    println!(
                        "pliant robot init: wrote {} (robot '{}', {} driven joints, end frame '{}')",
                        r.dir.display(),
                        r.name,
                        r.joints.len(),
                        r.end_frame
                    );
                    for (n, v, why) in &r.locked {
                        println!("  locked {n} at {v} ({why})");
                    }
                    println!(
                        "  plant stability check: w_max = {:.0} rad/s, {} substeps per 1 ms: w_max h = {:.3} (accepted <= {})",
                        r.omega_max,
                        r.substeps,
                        r.omega_max * 1e-3 / f64::from(r.substeps),
                        sim_plant::MAX_OMEGA_H
                    );
                    println!(
                        "  {:<24} {:>10} {:>16}",
                        "joint", "home rad", "observer bound rad"
                    );
                    for (i, j) in r.joints.iter().enumerate() {
                        println!(
                            "  {:<24} {:>10.4} {:>16.3e}",
                            j, r.home[i], r.observer_bound[i]
                        );
                    }
                    println!(
                        "  (observer bound = breakaway / (K_r K_l K_lp): the static motor-side error the friction observer leaves)"
                    );
                    println!(
                        "  friction is derived (Coulomb 3 % of the effort limit, breakaway = Coulomb): put your arm's identified [[plant.joint]] coulomb and breakaway in; a Stribeck dip (breakaway above Coulomb) makes a slowly moving joint stick and slip"
                    );
                    println!("next: pliant demo --robot {}", opts.out.display());
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("pliant robot init: error: {e:#}");
                    ExitCode::from(1)
                }
            }
        }
    }
}
