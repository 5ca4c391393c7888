//! [`PlantParams::validate`]: every value against its range and the joint
//! list against the model, in one fixed order (the top-level values and
//! tables, then each `[[joint]]` table in model order), each refusal naming
//! the field, the value and the accepted range ([`ParamsError`]).

use model::Model;

use crate::params::{JointParams, ParamsError, PlantParams};

fn check(
    field: impl FnOnce() -> String,
    value: f64,
    ok: bool,
    range: &'static str,
) -> Result<(), ParamsError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(ParamsError::OutOfRange {
            field: field(),
            value,
            range,
        })
    }
}

impl PlantParams {
    /// Check every value against its range and the joint list against `model`.
    pub fn validate(&self, model: &Model) -> Result<(), ParamsError> {
        let p = self;
        check(
            || "control_period".into(),
            p.control_period,
            p.control_period > 0.0,
            "> 0 s",
        )?;
        check(
            || "multi_rate_max_motion".into(),
            p.multi_rate_max_motion,
            p.multi_rate_max_motion > 0.0,
            "> 0 rad",
        )?;
        if p.substeps == 0 {
            return Err(ParamsError::OutOfRange {
                field: "substeps".into(),
                value: 0.0,
                range: ">= 1",
            });
        }
        check(
            || "brake.timeout".into(),
            p.brake.timeout,
            p.brake.timeout > 0.0,
            "> 0 s",
        )?;
        let sign = p.sensor.torque_sign;
        check(
            || "sensor.torque_sign".into(),
            sign,
            sign == 1.0 || sign == -1.0,
            "+1 or -1",
        )?;
        let l = &p.limits;
        check(
            || "limits.margin".into(),
            l.margin,
            l.margin >= 0.0,
            ">= 0 rad",
        )?;
        check(
            || "limits.stiffness".into(),
            l.stiffness,
            l.stiffness > 0.0,
            "> 0 Nm/rad",
        )?;
        check(
            || "limits.damping".into(),
            l.damping,
            l.damping >= 0.0,
            ">= 0 Nm*s/rad",
        )?;
        if p.switches.no_rotor_inertia && !p.switches.rigid {
            return Err(ParamsError::NoRotorInertiaNeedsRigid);
        }
        if p.joint.len() != model.nq() {
            return Err(ParamsError::JointCount {
                given: p.joint.len(),
                expected: model.nq(),
            });
        }
        for (i, (j, mj)) in p.joint.iter().zip(model.joints()).enumerate() {
            if j.name != mj.name {
                return Err(ParamsError::JointName {
                    index: i,
                    given: j.name.clone(),
                    expected: mj.name.clone(),
                });
            }
            j.validate(i, p.switches.rigid)?;
        }
        crate::scene::check_spheres(&p.contact_sphere, model)?;
        p.scene.check()
    }
}

impl JointParams {
    /// Check the `[[joint]]` table at index `i` against its ranges; `rigid`:
    /// `switches.rigid` (which allows zero rotor inertia).
    fn validate(&self, i: usize, rigid: bool) -> Result<(), ParamsError> {
        let f = |name: &str| format!("joint[{i}].{name}");
        let b = self.rotor_inertia;
        check(|| f("rotor_inertia"), b, b >= 0.0, ">= 0 kg*m^2")?;
        if !rigid && b <= 0.0 {
            return Err(ParamsError::RotorInertiaOnElasticJoint {
                field: f("rotor_inertia"),
                value: b,
            });
        }
        check(
            || f("stiffness"),
            self.stiffness,
            self.stiffness > 0.0,
            "> 0 Nm/rad",
        )?;
        check(
            || f("damping"),
            self.damping,
            self.damping >= 0.0,
            ">= 0 Nm*s/rad",
        )?;
        check(
            || f("torque_constant"),
            self.torque_constant,
            self.torque_constant > 0.0,
            "> 0 Nm/A",
        )?;
        check(
            || f("current_limit"),
            self.current_limit,
            self.current_limit > 0.0,
            "> 0 A",
        )?;
        check(
            || f("coulomb"),
            self.coulomb,
            self.coulomb >= 0.0,
            ">= 0 Nm",
        )?;
        check(
            || f("breakaway"),
            self.breakaway,
            self.breakaway >= self.coulomb,
            ">= coulomb, Nm",
        )?;
        check(
            || f("viscous"),
            self.viscous,
            self.viscous >= 0.0,
            ">= 0 Nm*s/rad",
        )?;
        check(
            || f("stribeck_velocity"),
            self.stribeck_velocity,
            self.stribeck_velocity > 0.0,
            "> 0 rad/s",
        )?;
        check(
            || f("stick_velocity"),
            self.stick_velocity,
            self.stick_velocity > 0.0,
            "> 0 rad/s",
        )?;
        check(
            || f("position_resolution"),
            self.position_resolution,
            self.position_resolution >= 0.0,
            ">= 0 rad (0 = none)",
        )?;
        let vr = self.velocity_resolution;
        check(
            || f("velocity_resolution"),
            vr,
            vr >= 0.0,
            ">= 0 rad/s (0 = none)",
        )?;
        check(
            || f("torque_noise"),
            self.torque_noise,
            self.torque_noise >= 0.0,
            ">= 0 Nm",
        )?;
        check(|| f("torque_bias"), self.torque_bias, true, "finite Nm")?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gen3_defaults_validate_against_the_gen3_model() {
        let p = PlantParams::gen3();
        p.validate(&Model::gen3()).unwrap();
        assert_eq!(p.joint.len(), 7);
        assert_eq!(p.joint[0].torque_constant, 11.0);
        assert_eq!(p.joint[6].current_limit, 4.0);
        assert!((p.substep() - 1e-4).abs() < 1e-15);
    }

    #[test]
    fn negative_stiffness_names_field_value_and_range() {
        let mut p = PlantParams::gen3();
        p.joint[2].stiffness = -5.0;
        let e = p.validate(&Model::gen3()).unwrap_err();
        assert_eq!(
            e,
            ParamsError::OutOfRange {
                field: "joint[2].stiffness".into(),
                value: -5.0,
                range: "> 0 Nm/rad"
            }
        );
        assert_eq!(
            e.to_string(),
            "plant parameter joint[2].stiffness = -5: accepted > 0 Nm/rad"
        );
    }

    #[test]
    fn zero_rotor_inertia_on_an_elastic_joint_is_refused_but_allowed_rigid() {
        let mut p = PlantParams::gen3();
        p.joint[4].rotor_inertia = 0.0;
        let e = p.validate(&Model::gen3()).unwrap_err();
        assert!(
            matches!(e, ParamsError::RotorInertiaOnElasticJoint { ref field, value } if field == "joint[4].rotor_inertia" && value == 0.0)
        );
        assert!(e.to_string().contains("joint[4].rotor_inertia = 0"), "{e}");
        p.switches.rigid = true;
        p.validate(&Model::gen3()).unwrap();
    }

    #[test]
    fn no_rotor_inertia_switch_needs_rigid() {
        let mut p = PlantParams::gen3();
        p.switches.no_rotor_inertia = true;
        assert_eq!(
            p.validate(&Model::gen3()),
            Err(ParamsError::NoRotorInertiaNeedsRigid)
        );
    }

    #[test]
    fn nan_and_bad_values_are_refused() {
        let m = Model::gen3();
        let mut p = PlantParams::gen3();
        p.joint[0].current_limit = f64::NAN;
        assert!(
            p.validate(&m)
                .unwrap_err()
                .to_string()
                .contains("joint[0].current_limit = NaN")
        );
        let mut p = PlantParams::gen3();
        p.joint[1].breakaway = 1.0;
        assert!(
            p.validate(&m)
                .unwrap_err()
                .to_string()
                .contains("joint[1].breakaway = 1: accepted >= coulomb")
        );
        let mut p = PlantParams::gen3();
        p.sensor.torque_sign = 0.5;
        assert!(p.validate(&m).is_err());
        let mut p = PlantParams::gen3();
        p.joint.pop();
        assert_eq!(
            p.validate(&m),
            Err(ParamsError::JointCount {
                given: 6,
                expected: 7
            })
        );
        let mut p = PlantParams::gen3();
        p.joint[3].name = "elbow".into();
        assert!(p.validate(&m).unwrap_err().to_string().contains("'elbow'"));
    }
}
