//! Simulated elastic-joint arm: the plant Pliant's controller is tested
//! against. IPC-free; the `sim-plant` process is a thin loop around [`Plant`].
//!
//! ```
//! use model::Model;
//! use sim_plant::{Command, Plant, PlantParams};
//!
//! let mut plant = Plant::new(Model::gen3(), PlantParams::gen3())?;
//! plant.reset_at_rest(&[0.0; 7])?;
//! let current = [0.0; 7];
//! let readings = plant.step(Some(&Command { current: &current, brake: false }))?;
//! assert_eq!(readings.theta.len(), 7);
//! assert!(plant.true_state().t > 0.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Model (per joint i, SI units, everything at the joint output)
//! - link side, from `model`: M(q) q̈ + C(q, q̇) q̇ + g(q) = τ_J + Jᵀ F_ext + τ_stop;
//! - motor side: B θ̈ + τ_J + τ_f(θ̇) = τ_m, τ_m = k_t · sat(i_cmd, ±i_max);
//! - joint: τ_J = Ks (θ − q) + Ds (θ̇ − q̇);
//! - friction τ_f: Karnopp stiction with a Coulomb + viscous + Stribeck slip
//!   curve ([`friction`]);
//! - end stops: a stiff, damped spring `limits.margin` beyond each finite URDF
//!   limit, on the link (continuous joints have none);
//! - brakes: lock the motors (θ̇ = 0, θ held, no motor current) on request or
//!   after `brake.timeout` without a command; the link still rests on its
//!   spring;
//! - sensors: θ and θ̇ quantised, τ_s = sign (τ_J + bias) + N(0, σ²) from a
//!   ChaCha8 RNG seeded by `seed`; the true state is [`Plant::true_state`].
//!
//! Switches: `rigid` (θ = q, (M + B) q̈ + C q̇ + g + τ_f = τ_m + …),
//! `frictionless`, `no_rotor_inertia` (rigid only), `no_limits`.
//!
//! # Integration
//! Semi-implicit Euler with `substeps` per control period (Gen3: 10 → 0.1 ms,
//! 10 kHz), see [`integrate`]. By default ([`Integrator::MultiRate`]) the
//! link's rigid-body dynamics (M(q), C(q, q̇) q̇ + g(q)) are evaluated once
//! per control period and the stiff springs, motors and friction are
//! substepped against them; [`Integrator::AbaPerSubstep`] runs ABA in every
//! substep and is the reference it is tested against. `Plant::new` computes the
//! fastest natural frequency ω_max of the linearised plant at q = 0 (link
//! inertias M(q), rotor inertias B, joint and end-stop stiffnesses) and
//! refuses a substep with ω_max h > [`MAX_OMEGA_H`] (semi-implicit Euler is
//! stable for ω h < 2). For the Gen3 defaults ω_max ≈ 3.6e3 rad/s at q = 0
//! (≈ 570 Hz: the stretched arm's tiny inertias about joints 1, 3, 5 and the
//! wrist, 0.0007–0.008 kg·m², on their 3500–4000 Nm/rad springs; 2.5e3 rad/s
//! at the home pose). h = 0.1 ms gives ω_max h ≈ 0.36: a factor ≈ 5.5 from
//! the stability limit. The motor modes (√(Ks/B) ≈ 115–140 rad/s) are slow
//! beside it. Rigid mode with rotor inertia has ω_max ≈ 330 rad/s (end stops
//! on M + B) and runs at one substep per millisecond.

#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod contact;
pub mod energy;
mod error;
pub mod friction;
pub mod integrate;
pub mod params;
mod plant;
pub mod scene;
mod stability;
mod touch;
mod validate;

pub use energy::Energy;
pub use error::{PlantError, StateError, StepError, WrenchError};
pub use friction::{Friction, FrictionParams, karnopp, slip};
pub use params::{
    BrakeParams, DEFAULTS_TOML, Integrator, JointParams, LimitParams, ParamsError, PlantParams,
    SensorParams, Switches,
};
pub use plant::{Command, MAX_OMEGA_H, Plant, Readings, TrueState, quantise};
pub use stability::max_natural_frequency;
pub use touch::{ActiveContact, ContactProbe};
