//! Motor-side friction τ_f(θ̇): Coulomb + viscous + Stribeck while slipping,
//! Karnopp stiction near zero speed.
//!
//! Pure functions over [`FrictionParams`]; the plant calls [`karnopp`] once per
//! joint and substep.
//!
//! Karnopp (1985): inside a small velocity band |θ̇| < v_stick the motor is
//! treated as stuck, and friction takes whatever value keeps it stuck — the
//! net torque of everything else on the rotor — as long as that stays within
//! the breakaway torque τ_s. Above τ_s it breaks away with τ_s opposing the
//! net torque; outside the band the slip curve applies. Unlike a smooth
//! tanh, this holds the motor at exactly zero speed below breakaway.

/// Friction parameters of one joint, at the output, SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionParams {
    /// Coulomb level τ_c, Nm.
    pub coulomb: f64,
    /// Breakaway (static) level τ_s ≥ τ_c, Nm.
    pub breakaway: f64,
    /// Viscous coefficient, Nm·s/rad.
    pub viscous: f64,
    /// Stribeck velocity v_s, rad/s.
    pub stribeck_velocity: f64,
    /// Karnopp stick band v_stick, rad/s.
    pub stick_velocity: f64,
}

/// Result of the Karnopp model for one joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Friction {
    /// Friction torque τ_f, Nm, in the motor equation B θ̈ + τ_J + τ_f = τ_m
    /// (positive opposes positive θ̇).
    pub tau: f64,
    /// True when the motor is stuck: the caller sets θ̇ = 0 and θ̈ = 0.
    pub stuck: bool,
}

/// Slip friction at motor speed `v` (rad/s), Nm: the Stribeck curve
/// (τ_c + (τ_s − τ_c) e^{−(v/v_s)²}) sign(v) + viscous · v. Zero at v = 0.
#[inline]
pub fn slip(v: f64, p: &FrictionParams) -> f64 {
    let r = v / p.stribeck_velocity;
    let level = p.coulomb + (p.breakaway - p.coulomb) * (-(r * r)).exp();
    // `signum` of +0.0 is 1; friction at exactly zero speed must be zero.
    let s = if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    };
    level * s + p.viscous * v
}

/// Karnopp friction at motor speed `v` (rad/s) when the other torques on the
/// rotor sum to `tau_net` (Nm, = τ_m − τ_J; positive accelerates positively).
#[inline]
pub fn karnopp(v: f64, tau_net: f64, p: &FrictionParams) -> Friction {
    if v.abs() < p.stick_velocity {
        if tau_net.abs() <= p.breakaway {
            Friction {
                tau: tau_net,
                stuck: true,
            }
        } else {
            Friction {
                tau: p.breakaway * tau_net.signum(),
                stuck: false,
            }
        }
    } else {
        Friction {
            tau: slip(v, p),
            stuck: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: FrictionParams = FrictionParams {
        coulomb: 2.0,
        breakaway: 2.6,
        viscous: 2.0,
        stribeck_velocity: 0.02,
        stick_velocity: 1e-3,
    };

    #[test]
    fn sticks_below_breakaway_with_friction_equal_to_the_net_torque() {
        for tau_net in [0.0, 1.0, -2.5, 2.6, -2.6] {
            let f = karnopp(0.0, tau_net, &P);
            assert!(f.stuck, "tau_net {tau_net}");
            assert_eq!(f.tau, tau_net);
            // Still inside the band, not exactly zero speed.
            assert!(karnopp(5e-4, tau_net, &P).stuck);
        }
    }

    #[test]
    fn breaks_away_above_breakaway_with_the_static_level() {
        let f = karnopp(0.0, 2.7, &P);
        assert!(!f.stuck);
        assert_eq!(f.tau, 2.6);
        let f = karnopp(-2e-4, -10.0, &P);
        assert!(!f.stuck);
        assert_eq!(f.tau, -2.6);
        // Net acceleration is positive: 2.7 - 2.6.
        assert!(2.7 - karnopp(0.0, 2.7, &P).tau > 0.0);
    }

    #[test]
    fn slips_outside_the_band_whatever_the_net_torque() {
        let f = karnopp(0.1, 0.0, &P);
        assert!(!f.stuck);
        assert_eq!(f.tau, slip(0.1, &P));
        assert!(f.tau > 0.0, "friction opposes motion");
    }

    #[test]
    fn slip_curve_has_stribeck_peak_coulomb_plateau_and_viscous_slope() {
        // Just above zero: close to breakaway.
        assert!((slip(1e-6, &P) - 2.6).abs() < 1e-5);
        // Many Stribeck velocities out: Coulomb + viscous.
        assert!((slip(1.0, &P) - (2.0 + 2.0)).abs() < 1e-9);
        // Odd function, zero at zero.
        assert_eq!(slip(0.0, &P), 0.0);
        assert_eq!(slip(-0.05, &P), -slip(0.05, &P));
        // The Stribeck dip: friction falls between 0 and ~2 v_s before viscous wins.
        assert!(slip(0.04, &P) < slip(0.001, &P));
    }

    #[test]
    fn slip_friction_never_adds_power() {
        let mut v = -2.0;
        while v <= 2.0 {
            assert!(slip(v, &P) * v >= 0.0, "v = {v}");
            v += 0.0137;
        }
    }
}
