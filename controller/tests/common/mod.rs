//! Shared helpers of the controller's integration tests.
#![allow(dead_code)]

use controller::{Controller, ControllerConfig};
use model::Model;

/// One revolute joint about +y with a 2 kg point-like link whose centre of
/// mass is 0.5 m along the link's x axis: g(q) = -2 * 9.81 * 0.5 * cos(q) Nm.
pub const PENDULUM_URDF: &str = r#"<?xml version="1.0"?>
<robot name="pendulum">
  <link name="base"/>
  <link name="arm">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/>
    </inertial>
  </link>
  <link name="tip"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="50" velocity="3"/>
  </joint>
  <joint name="tip_joint" type="fixed">
    <parent link="arm"/><child link="tip"/><origin xyz="1 0 0" rpy="0 0 0"/>
  </joint>
</robot>
"#;

/// Two revolute joints about +z (vertical, so g(q) = 0), links 1 m long
/// along x, end frame `tip` at the end of the second link.
pub const PLANAR2_URDF: &str = r#"<?xml version="1.0"?>
<robot name="planar2">
  <link name="base"/>
  <link name="l1">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <link name="l2">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <link name="tip"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" effort="50" velocity="3"/>
  </joint>
  <joint name="j2" type="continuous">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit effort="50" velocity="3"/>
  </joint>
  <joint name="tip_joint" type="fixed">
    <parent link="l2"/><child link="tip"/><origin xyz="1 0 0" rpy="0 0 0"/>
  </joint>
</robot>
"#;

/// Gains for an n-joint test robot with no extensions (the trajectory off:
/// a goal is the law's target at once), as a complete TOML.
pub fn plain_config(n: usize, gains: &str) -> ControllerConfig {
    let v = |x: f64| format!("[{}]", vec![x.to_string(); n].join(", "));
    let base = format!(
        "dt = 0.001\nalpha = 0.8\nhold = \"joint\"\n[gains]\nkp = {}\nkd = {}\nks = {}\nkr = {}\nkl = {}\nklp = {}\n\
         ktp = [200, 200, 200, 100, 100, 100]\nktd = [40, 40, 40, 20, 20, 20]\n\
         [torque_limit]\nenabled = false\n[torque_rate_limit]\nenabled = false\nmax_rate = 1000\n\
         [null_space]\nenabled = false\nstiffness = 0\ndamping = 1\nlambda = 0.01\n\
         [setpoint_filter]\nenabled = false\ntime_constant = 0.1\n\
         [setpoint_step]\nenabled = false\nmax_joint = 0.5\nmax_position = 0.2\nmax_rotation = 0.5\n[shortest_path]\nenabled = false\n\
         [joint_limit_push]\nenabled = false\nmargin = 0.1\nstiffness = 50\n",
        v(20.0),
        v(2.0),
        v(4000.0),
        v(0.3),
        v(75.0),
        v(5.0)
    );
    ControllerConfig::from_toml_str(&base)
        .unwrap()
        .merged_with_toml("[trajectory]\nenabled = false\n")
        .unwrap()
        .merged_with_toml(gains)
        .unwrap()
}

/// Gen3 defaults with every extension off: the pure formulation (no
/// trajectory and no setpoint step bound: these tests jump the target on
/// purpose).
pub fn gen3_pure() -> ControllerConfig {
    ControllerConfig::gen3_default()
        .merged_with_toml(
            "[torque_limit]\nenabled = false\n[shortest_path]\nenabled = false\n[setpoint_step]\nenabled = false\n[trajectory]\nenabled = false\n",
        )
        .unwrap()
}

/// The Gen3 defaults with the trajectory off: a goal is the law's target
/// at once (what the tests of the law's response to a step need).
pub fn gen3_steps() -> ControllerConfig {
    ControllerConfig::gen3_default()
        .merged_with_toml("[trajectory]\nenabled = false\n")
        .unwrap()
}

pub fn controller(config: &ControllerConfig, model: &Model) -> Controller {
    Controller::new(config, model.clone()).unwrap()
}

/// `|a - b| <= tol` entrywise, with a message naming `what`.
pub fn assert_close(what: &str, a: &[f64], b: &[f64], tol: f64) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!((x - y).abs() <= tol, "{what}[{i}]: {x} vs {y} (tol {tol})");
    }
}
