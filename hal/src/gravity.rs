//! The arm's static joint torques g(q), handed to a backend whose device
//! compensates gravity itself (a Franka arm adds its own g(q) to every
//! torque command, so it is sent τ_c − g(q)). `hal` links no model: the
//! `hal` process builds a [`GravitySource`] from the robot package
//! (`hal-node`, on `model`) and hands it over in
//! [`crate::registry::OpenContext::gravity`].

/// g(q) of one backend instance; see the module docs.
pub trait Gravity: Send {
    /// Writes g(q) into `tau_g`, Nm, at the link-side positions `q`, rad
    /// (both the arm's joint count long). Allocation-free: it runs every
    /// period.
    fn gravity(&mut self, q: &[f64], tau_g: &mut [f64]);
}

/// Makes a [`Gravity`] for each backend opened (each gets its own
/// preallocated workspace).
pub trait GravitySource: Sync {
    /// A fresh instance.
    fn make(&self) -> Box<dyn Gravity>;
    /// Where the figures come from (for error messages and reports).
    fn describe(&self) -> String;
    /// The payload the model carries (`robot.payload` of the package), as
    /// a device that models its own load takes it: g(q) includes it, so
    /// such a device must be told of it too. `Ok(None)`: no payload;
    /// `Err`: a payload that cannot be given in the flange's frame (the
    /// message names the package key), which the backend must refuse.
    fn flange_load(&self) -> Result<Option<FlangeLoad>, String> {
        Ok(None)
    }
}

/// A point-mass load in the frame of the arm's tool flange.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlangeLoad {
    /// Mass, kg (> 0).
    pub mass: f64,
    /// Centre of mass, m, in the flange's frame.
    pub com: [f64; 3],
}

impl core::fmt::Debug for dyn GravitySource + '_ {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "GravitySource({})", self.describe())
    }
}
