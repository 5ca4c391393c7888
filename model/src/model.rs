//! The immutable robot model: joints, body inertias and named frames.

use crate::error::ModelError;
use crate::math::{ComInertia, Inertia, Isometry3, Real, Vector3};
use nalgebra::{Point3, Unit};

/// The kinds of one-degree-of-freedom joint Pliant models.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about `axis` within `[lower, upper]`, rad.
    Revolute,
    /// Rotation about `axis` without limits, rad.
    Continuous,
    /// Translation along `axis` within `[lower, upper]`, m.
    Prismatic,
}

impl JointKind {
    /// The URDF name of the kind.
    pub fn as_str(self) -> &'static str {
        match self {
            JointKind::Revolute => "revolute",
            JointKind::Continuous => "continuous",
            JointKind::Prismatic => "prismatic",
        }
    }
}

/// Which of the few axis forms a joint has; `Z` is what most URDFs use and
/// gets the cheapest rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum AxisForm {
    X,
    Y,
    Z,
    General,
}

/// One moving joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// URDF joint name.
    pub name: String,
    /// Joint kind.
    pub kind: JointKind,
    /// Index of the parent joint (the joint that moves the parent body), or
    /// `None` when the parent body is the root.
    pub parent: Option<usize>,
    /// Parent body index (0 = root, `j + 1` = body of joint `j`).
    pub parent_body: usize,
    /// Unit axis in the joint frame (the child body's frame).
    pub axis: Unit<Vector3>,
    /// Placement of the joint frame in the parent body frame at q = 0
    /// (fixed joints between the bodies already folded in).
    pub origin: Isometry3,
    /// Lower position limit, rad or m (`-inf` for continuous joints).
    pub lower: Real,
    /// Upper position limit, rad or m (`+inf` for continuous joints).
    pub upper: Real,
    /// Velocity limit from the URDF, rad/s or m/s.
    pub velocity: Real,
    /// Effort limit from the URDF, Nm or N.
    pub effort: Real,
    pub(crate) axis_form: AxisForm,
}

/// A named frame: every URDF link has one, fixed joints keep theirs.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Link name from the URDF.
    pub name: String,
    /// The body the frame is rigidly attached to (0 = root).
    pub body: usize,
    /// Placement of the frame in that body's frame.
    pub placement: Isometry3,
}

/// Index of a frame in [`Model::frames`]; obtain it with [`Model::frame_id`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FrameId(pub usize);

/// The immutable robot model. Build it with [`Model::from_urdf_str`],
/// [`Model::from_urdf_file`] or [`Model::gen3`].
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    pub(crate) name: String,
    pub(crate) joints: Vec<Joint>,
    /// Inertia of each body in its own frame (index 0 = root).
    pub(crate) bodies: Vec<Inertia>,
    /// The same inertias about their centres of mass (kept in step with `bodies`).
    pub(crate) bodies_c: Vec<ComInertia>,
    pub(crate) body_names: Vec<String>,
    pub(crate) frames: Vec<Frame>,
    pub(crate) gravity: Vector3,
    pub(crate) end_frame: FrameId,
}

impl Model {
    /// Robot name from the URDF.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of position coordinates (one per moving joint).
    pub fn nq(&self) -> usize {
        self.joints.len()
    }

    /// Number of velocity coordinates (equal to [`Model::nq`]: all joints have one DOF).
    pub fn nv(&self) -> usize {
        self.joints.len()
    }

    /// The moving joints, in joint-vector order.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// All named frames.
    pub fn frames(&self) -> &[Frame] {
        &self.frames
    }

    /// Name of each body (the URDF link that starts it; index 0 = root).
    pub fn body_names(&self) -> &[String] {
        &self.body_names
    }

    /// Mass of each body after folding fixed joints and payloads in, kg.
    pub fn body_masses(&self) -> Vec<Real> {
        self.bodies.iter().map(|b| b.m).collect()
    }

    /// Inertia of each body in its own frame (index 0 = root), fixed links and
    /// payloads folded in.
    pub fn body_inertias(&self) -> &[Inertia] {
        &self.bodies
    }

    /// Total mass including the root body and payloads, kg.
    pub fn total_mass(&self) -> Real {
        self.bodies.iter().map(|b| b.m).sum()
    }

    /// Gravity in world axes, m/s².
    pub fn gravity(&self) -> Vector3 {
        self.gravity
    }

    /// Set gravity in world axes, m/s².
    pub fn set_gravity(&mut self, g: Vector3) {
        self.gravity = g;
    }

    /// The last frame of the chain: the deepest frame whose body is the last
    /// moving body (for the Gen3, `end_effector_link`).
    pub fn end_frame(&self) -> FrameId {
        self.end_frame
    }

    /// The frame called `name`, or an error that lists every frame.
    pub fn frame_id(&self, name: &str) -> Result<FrameId, ModelError> {
        self.frames
            .iter()
            .position(|f| f.name == name)
            .map(FrameId)
            .ok_or_else(|| ModelError::UnknownFrame {
                name: name.to_string(),
                known: self
                    .frames
                    .iter()
                    .map(|f| f.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// Index of the joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Chain of joint indices from the root to `body` (body 0 has none), root first.
    pub fn support(&self, body: usize) -> Vec<usize> {
        let mut out = Vec::new();
        let mut j = body.checked_sub(1);
        while let Some(i) = j {
            out.push(i);
            j = self.joints[i].parent;
        }
        out.reverse();
        out
    }

    /// Attach a point mass of `mass` kg at `position` (m, in the frame's axes)
    /// to frame `frame`, e.g. a gripper lumped at its centre of mass.
    pub fn add_point_mass(
        &mut self,
        frame: &str,
        mass: Real,
        position: Vector3,
    ) -> Result<(), ModelError> {
        if !(mass.is_finite() && mass > 0.0) {
            return Err(ModelError::BadPayload { mass });
        }
        for (i, v) in position.iter().enumerate() {
            if !v.is_finite() {
                return Err(ModelError::NonFinite {
                    arg: "payload position".into(),
                    index: i,
                    value: *v,
                });
            }
        }
        let id = self.frame_id(frame)?;
        let f = &self.frames[id.0];
        let c = f.placement * Point3::from(position);
        self.bodies[f.body] =
            self.bodies[f.body] + Inertia::from_com(mass, &c.coords, &nalgebra::Matrix3::zeros());
        self.bodies_c[f.body] = ComInertia::from_inertia(&self.bodies[f.body]);
        Ok(())
    }

    /// Check that `v` is a joint vector: length [`Model::nq`], every entry finite.
    /// `arg` names the argument in the error.
    pub fn check_vector(&self, arg: &str, v: &[Real]) -> Result<(), ModelError> {
        if v.len() != self.nq() {
            return Err(ModelError::WrongLength {
                arg: arg.to_string(),
                got: v.len(),
                expected: self.nq(),
            });
        }
        if let Some((index, value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(ModelError::NonFinite {
                arg: arg.to_string(),
                index,
                value: *value,
            });
        }
        Ok(())
    }
}
