//! The package's files as text: robot.toml (every value beside its
//! formula) and SOURCE.md.

use std::fmt::Write as _;

use crate::derive::Derived;
use crate::{
    BREAKAWAY_RATIO, COULOMB_FRACTION, DEFLECTION_AT_RATED, DT, HOME_CANDIDATES, HOME_MARGIN, KL,
    KLP, NOISE_FRACTION, OMEGA_H_TARGET, OMEGA_MOTOR, SPRING_ZETA, ZETA_JOINT, ZETA_TASK, names,
    sig,
};

fn list(v: &[f64]) -> String {
    format!(
        "[{}]",
        v.iter().map(|x| num(*x)).collect::<Vec<_>>().join(", ")
    )
}

/// A TOML matrix, a list of rows.
fn rows(m: &[Vec<f64>]) -> String {
    format!(
        "[{}]",
        m.iter().map(|r| list(r)).collect::<Vec<_>>().join(", ")
    )
}

/// A TOML float (always with a decimal point or exponent).
fn num(x: f64) -> String {
    let s = format!("{x}");
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

impl Derived {
    /// robot.toml, each value with its formula in a comment. One
    /// `writeln!` per section in file order: as long as the file it writes.
    pub(crate) fn robot_toml(&self) -> String {
        let n = self.model.nq();
        let mut s = String::new();
        let effort: Vec<f64> = self.model.joints().iter().map(|j| j.effort).collect();
        let mii: Vec<f64> = (0..n).map(|i| sig(self.m[(i, i)], 3)).collect();
        let _ = writeln!(
            s,
            "# Pliant robot package written by `pliant robot init {}`.\n\
             # Every value below is derived from the URDF by the formula in its comment\n\
             # (defaults to start from, not identified figures: replace them with your\n\
             # arm's). Joints: {}. SI units throughout.\n",
            self.source,
            names(&self.model).join(", ")
        );
        let _ = writeln!(
            s,
            "[robot]\nname = {:?}\nurdf = {:?}",
            self.name, self.urdf_name
        );
        let _ = writeln!(
            s,
            "# Task-space frame and the frame pushes act on.\nend_frame = {:?}",
            self.end_frame
        );
        if !self.locked.is_empty() {
            for (n, v, why) in &self.locked {
                let _ = writeln!(s, "# locked: {n} at {v} ({why})");
            }
            let _ = writeln!(
                s,
                "locked = {{ {} }}",
                self.locked
                    .iter()
                    .map(|(n, v, _)| format!("{} = {}", toml_key(n), num(*v)))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        let _ = writeln!(
            s,
            "# Home pose, rad: of {HOME_CANDIDATES} poses inside the limits ({HOME_MARGIN} rad margin),\n\
             # the one with the largest manipulability sqrt(det(J J^T)) (J^T J for <= 6 joints)\n\
             # whose end frame is\n\
             # above the base and whose gravity torque is at most half of each effort limit.\n\
             home = {}\n",
            list(&self.home)
        );
        let _ = writeln!(
            s,
            "[demo]\n# rad: 0.2 toward the side of each joint's range with more room from home.\n\
             joint_step = {}\n\
             # m, world axes: 4 cm toward the base axis and 4 cm down from the home pose.\n\
             task_move = {}\n\
             # N along world x: ktp_x ({} N/m) x 10 cm.\n\
             push_force = {}\n\
             # rad, + on even and - on odd joints.\nobserver_step = 0.1\n",
            list(&self.joint_step),
            list(&self.task_move),
            num(self.ktp[0]),
            num(self.push_force)
        );
        let _ = writeln!(
            s,
            "[controller]\ndt = {}\n\n[controller.gains]\n\
             # M_ii(q_home), kg m^2 (the joint-space mass matrix at home): {}\n\
             # K_p = (M_ii + K_r) w_j^2, w_j = 2 pi 1 Hz, Nm/rad.\nkp = {}\n\
             # K_d = 2 zeta sqrt(K_p (M_ii + K_r)), zeta = {ZETA_JOINT}, Nm s/rad.\nkd = {}\n\
             # K_s = plant stiffness, Nm/rad.\nks = {}\n\
             # K_r = plant rotor_inertia, kg m^2.\nkr = {}\n\
             # K_l, K_lp, 1/s: the Gen3's observer rates.\nkl = {}\nklp = {}\n\
             # Lambda_ii of the task inertia (J (M + K_r)^-1 J^T)^-1 at home: {}\n\
             # K_tp = Lambda_ii w_t^2, w_t = 2 pi 1 Hz: N/m (x y z), Nm/rad (rotation).\nktp = {}\n\
             # K_td, N s/m and Nm s/rad: every joint-space mode of the task law at home damped at\n\
             # zeta = {ZETA_TASK}: D_q = 2 zeta A^1/2 (A^-1/2 J^T K_tp J A^-1/2)^1/2 A^1/2, A = M + K_r, and\n\
             # K_td = J^+T D_q J^+ (J^+ the pseudo-inverse; rows x y z rx ry rz). A diagonal\n\
             # 2 zeta sqrt(K_tp Lambda_ii) would leave its least damped mode ({:.2} Hz) at zeta {:.2}.\nktd = {}\n",
            num(DT),
            list(&mii),
            list(&self.kp),
            list(&self.kd),
            list(&self.ks),
            list(&self.b),
            list(&vec![KL; n]),
            list(&vec![KLP; n]),
            list(&self.lambda.iter().map(|v| sig(*v, 3)).collect::<Vec<_>>()),
            list(&self.ktp),
            self.diagonal_least_damped.0 / (2.0 * std::f64::consts::PI),
            self.diagonal_least_damped.1,
            rows(&self.ktd),
        );
        let _ = writeln!(
            s,
            "[plant]\n\
             # Fastest mode of the plant (springs, end stops, M(q)) at q = 0 and at home:\n\
             # w_max = {:.0} rad/s; substeps = the smallest >= 10 with w_max dt / substeps <= {OMEGA_H_TARGET}.\n\
             substeps = {}\n",
            self.omega_max, self.substeps
        );
        let _ = writeln!(
            s,
            "# The spheres each link touches the scene's obstacles with (centre m in the\n\
             # link's frame, radius m): {}. Edit freely.\ncontact_sphere = [",
            self.spheres_from
        );
        for c in &self.spheres {
            let _ = writeln!(
                s,
                "    {{ link = {:?}, center = [{:?}, {:?}, {:?}], radius = {:?} }},",
                c.link, c.center[0], c.center[1], c.center[2], c.radius
            );
        }
        let _ = writeln!(s, "]\n");
        for (i, j) in self.model.joints().iter().enumerate() {
            let _ = writeln!(
                s,
                "[[plant.joint]]\nname = {:?}\n\
                 # B = K_s / w_m^2, w_m = {OMEGA_MOTOR} rad/s (motor mode at 20 Hz).\nrotor_inertia = {}\n\
                 # K_s = effort / {DEFLECTION_AT_RATED} rad = {} Nm / {DEFLECTION_AT_RATED} rad.\nstiffness = {}\n\
                 # D_s = 2 x {SPRING_ZETA} sqrt(K_s M_ii).\ndamping = {}\n\
                 # Torque-commanded: 1 Nm per unit, the limit = the effort limit.\ntorque_constant = 1.0\ncurrent_limit = {}\n\
                 # Coulomb = {COULOMB_FRACTION} x effort; breakaway = {BREAKAWAY_RATIO} x Coulomb (no Stribeck dip: a dip is identified, not derived; with one, a creeping joint sticks and slips); viscous = Coulomb / velocity limit ({} rad/s).\n\
                 coulomb = {}\nbreakaway = {}\nviscous = {}\nstribeck_velocity = 0.02\nstick_velocity = 0.001\n\
                 # The Gen3's encoder figures; torque noise = {NOISE_FRACTION} x effort.\n\
                 position_resolution = 2.4e-5\nvelocity_resolution = 1.0e-4\ntorque_noise = {}\ntorque_bias = 0.0\n",
                j.name,
                num(self.b[i]),
                num(effort[i]),
                num(self.ks[i]),
                num(self.damping[i]),
                num(effort[i]),
                num(j.velocity),
                num(self.coulomb[i]),
                num(self.breakaway[i]),
                num(self.viscous[i]),
                num(self.noise[i]),
            );
        }
        let _ = writeln!(
            s,
            "[hal]\n# Torque-commanded (1 Nm per unit, limit = the URDF effort): put your\n\
             # drives' torque constants (Nm/A) and current limits (A) here.\n\
             torque_constant = {}\ncurrent_limit = {}",
            list(&vec![1.0; n]),
            list(&effort)
        );
        s
    }

    /// SOURCE.md: where the package came from.
    pub(crate) fn source_md(&self) -> String {
        format!(
            "# {}: where each figure comes from\n\n\
             `{}` is the URDF given to `pliant robot init` ({}): kinematics, inertias\n\
             and limits are that file's. Every other value of `robot.toml` is derived\n\
             from it by the formula in the comment beside the value (see `pliant robot\n\
             init --help`); they are defaults to start from, not identified figures.\n",
            self.name, self.urdf_name, self.source
        )
    }
}

/// A TOML key, quoted when it is not bare.
fn toml_key(k: &str) -> String {
    if !k.is_empty()
        && k.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
    {
        k.to_string()
    } else {
        format!("{k:?}")
    }
}
