//! A [`Model`] from a robot package ([`robots::Package`]): the URDF with the
//! package's locked joints, end frame and payload, and the package's
//! per-joint lists checked against the joints that result.

use robots::{Package, PackageError};

use crate::math::Vector3;
use crate::model::{FrameId, Model};

impl Model {
    /// The embedded Kinova Gen3 7-DOF (built-in package `gen3`), gravity
    /// (0, 0, -9.81) m/s², end frame `end_effector_link`.
    pub fn gen3() -> Model {
        Model::from_package(&Package::gen3()).expect("the built-in Gen3 package is valid (tested)")
    }

    /// The text of the embedded Gen3 URDF.
    pub fn gen3_urdf() -> &'static str {
        robots::BUILTIN[0].urdf
    }

    /// The model of `pkg`: its URDF with `[robot].locked` joints fixed at
    /// their values, `[robot].end_frame` as the end frame and
    /// `[robot.payload]` added to it. Checks, each error naming the file,
    /// key and value: the URDF builds; at least one driven joint; an end
    /// frame named when the driven joints branch; `robot.home` and
    /// `demo.joint_step` have one entry per driven joint, and home and
    /// home + step lie inside the joint limits.
    pub fn from_package(pkg: &Package) -> Result<Model, PackageError> {
        let mut model = Self::from_package_urdf(pkg)?;
        model.set_package_end_frame(pkg)?;
        if let Some(p) = &pkg.robot.payload
            && p.mass > 0.0
        {
            let frame = model.frames()[model.end_frame().0].name.clone();
            model
                .add_point_mass(&frame, p.mass, Vector3::new(p.com[0], p.com[1], p.com[2]))
                .map_err(|e| pkg.error("robot.payload", format!("robot.payload: {e}")))?;
        }
        model.check_package_joint_lists(pkg)?;
        if pkg.robot.flange.is_some() {
            model.package_flange(pkg)?;
        }
        Ok(model)
    }

    /// `robot.flange`: the frame, which must be rigidly attached to the
    /// end frame's body (a load given at the end frame is fixed in it).
    fn package_flange(&self, pkg: &Package) -> Result<Option<FrameId>, PackageError> {
        let Some(name) = &pkg.robot.flange else {
            return Ok(None);
        };
        let id = self
            .frame_id(name)
            .map_err(|e| pkg.error("robot.flange", format!("robot.flange = {name:?}: {e}")))?;
        let end = &self.frames()[self.end_frame().0];
        let flange = &self.frames()[id.0];
        if flange.body != end.body {
            return Err(pkg.error(
                "robot.flange",
                format!(
                    "robot.flange = {name:?} moves against the end frame {:?} (a joint lies between them): accepted a link fixed to the end frame's body '{}'",
                    end.name,
                    self.body_names()[end.body]
                ),
            ));
        }
        Ok(Some(id))
    }

    /// `[robot.payload]` as a device that models its own load takes it:
    /// mass, kg, and centre of mass, m, in the axes of `robot.flange`
    /// (this model is the package's, built by [`Model::from_package`]).
    /// `None` without a payload; an error naming `robot.flange` when the
    /// package has a payload but no flange.
    pub fn package_payload_at_flange(
        &self,
        pkg: &Package,
    ) -> Result<Option<(f64, [f64; 3])>, PackageError> {
        let Some(p) = pkg.robot.payload.as_ref().filter(|p| p.mass > 0.0) else {
            return Ok(None);
        };
        let Some(flange) = self.package_flange(pkg)? else {
            return Err(pkg.error(
                "robot.payload",
                format!(
                    "robot.payload.mass = {} kg with no robot.flange: a backend whose device models its own load takes it in the flange's frame: accepted robot.flange = a link of the URDF (Franka: \"panda_link8\" or \"fr3_link8\")",
                    p.mass
                ),
            ));
        };
        let end = &self.frames()[self.end_frame().0];
        let flange = &self.frames()[flange.0];
        // Both are fixed in one body: end -> body -> flange.
        let c_body = end.placement * nalgebra::Point3::new(p.com[0], p.com[1], p.com[2]);
        let c = flange.placement.inverse() * c_body;
        Ok(Some((p.mass, [c.x, c.y, c.z])))
    }

    /// The package's URDF with its locked joints fixed: at least one joint
    /// left to drive.
    fn from_package_urdf(pkg: &Package) -> Result<Model, PackageError> {
        let locked = pkg.locked();
        let model = Model::from_urdf_str_locked(&pkg.urdf, &locked).map_err(|e| match e {
            crate::ModelError::Locked { ref joint, .. } => pkg.error(
                &format!("robot.locked.{joint}"),
                format!("robot.locked.{joint}: {e}"),
            ),
            other => PackageError {
                file: pkg.urdf_file.clone(),
                line: None,
                key: None,
                message: other.to_string(),
            },
        })?;
        if model.nq() == 0 {
            return Err(PackageError {
                file: pkg.urdf_file.clone(),
                line: None,
                key: None,
                message: format!(
                    "the URDF has no movable joint{}: accepted at least one revolute, continuous or prismatic joint",
                    if locked.is_empty() {
                        String::new()
                    } else {
                        format!(" besides the {} locked in robot.locked", locked.len())
                    }
                ),
            });
        }
        Ok(model)
    }

    /// `robot.end_frame` as the end frame; without it the URDF's own (the
    /// deepest frame on the last moving body), which needs the driven joints
    /// to form one chain (a branching arm must name its end frame).
    fn set_package_end_frame(&mut self, pkg: &Package) -> Result<(), PackageError> {
        match &pkg.robot.end_frame {
            Some(name) => self.set_end_frame(name).map_err(|e| {
                pkg.error(
                    "robot.end_frame",
                    format!("robot.end_frame = {name:?}: {e}"),
                )
            })?,
            None => {
                if let Some(at) = self.branch() {
                    return Err(pkg.error(
                        "robot.end_frame",
                        format!(
                            "robot.end_frame is not given and the driven joints branch below '{at}' ({}): accepted a link name in robot.end_frame, or the other branches' joints in robot.locked",
                            self
                                .joints()
                                .iter()
                                .filter(|j| self.body_names()[j.parent_body] == at)
                                .map(|j| j.name.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// `robot.home` and `demo.joint_step`: one entry per driven joint, and
    /// home and home + step inside the joint limits.
    fn check_package_joint_lists(&self, pkg: &Package) -> Result<(), PackageError> {
        let n = self.nq();
        let names = || {
            self.joints()
                .iter()
                .map(|j| j.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        };
        for (key, list) in [
            ("robot.home", &pkg.robot.home),
            ("demo.joint_step", &pkg.demo.joint_step),
        ] {
            if list.len() != n {
                return Err(pkg.error(
                    key,
                    format!(
                        "{key} has {} entries: accepted {n}, one per driven joint ({})",
                        list.len(),
                        names()
                    ),
                ));
            }
        }
        for (i, j) in self.joints().iter().enumerate() {
            let home = pkg.robot.home[i];
            let to = home + pkg.demo.joint_step[i];
            if home < j.lower || home > j.upper {
                return Err(pkg.error(
                    &format!("robot.home[{i}]"),
                    format!(
                        "robot.home[{i}] ({}) = {home}: accepted {}..={} (the joint's limits)",
                        j.name, j.lower, j.upper
                    ),
                ));
            }
            if to < j.lower || to > j.upper {
                return Err(pkg.error(
                    &format!("demo.joint_step[{i}]"),
                    format!(
                        "demo.joint_step[{i}] ({}) = {} takes the joint from {home} to {to}: accepted a step ending in {}..={} (the joint's limits)",
                        j.name, pkg.demo.joint_step[i], j.lower, j.upper
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Make the frame `name` the end frame.
    pub fn set_end_frame(&mut self, name: &str) -> Result<(), crate::ModelError> {
        self.end_frame = self.frame_id(name)?;
        Ok(())
    }

    /// Whether the driven joints form one chain from the root (each joint's
    /// parent is the one before it).
    pub fn is_chain(&self) -> bool {
        self.branch().is_none()
    }

    /// The first body (by name) below which two driven joints start, if any.
    pub fn branch(&self) -> Option<String> {
        let joints = self.joints();
        for (i, j) in joints.iter().enumerate() {
            if joints[..i].iter().any(|k| k.parent_body == j.parent_body) {
                return Some(self.body_names()[j.parent_body].clone());
            }
        }
        None
    }

    /// The id of the frame of body `body` itself (its link frame).
    pub fn body_frame(&self, body: usize) -> Option<FrameId> {
        self.frames()
            .iter()
            .position(|f| f.body == body)
            .map(FrameId)
    }
}
