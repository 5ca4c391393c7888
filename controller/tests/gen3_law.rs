//! Whole steps on the Gen3 against a plain dense re-derivation written here,
//! and the law's limiting cases (K_l = 0, rest, start and restart).

use crate::common;

use common::{assert_close, gen3_pure};
use controller::{Controller, ControllerConfig, Mode, Reading, Setpoint};
use model::math::{Jacobian, JointVector};
use model::{
    Data, Model, ReferenceFrame, forward_kinematics, frame_jacobian, frame_placement, rnea,
};
use nalgebra::{DMatrix, DVector, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The formulation written the plain way: dense matrices, explicit inverses,
/// gravity as RNEA(q, 0, 0), the rotation error from a rotation matrix.
struct Dense {
    kp: DMatrix<f64>,
    kd: DMatrix<f64>,
    ks: DMatrix<f64>,
    kr: DMatrix<f64>,
    kl: DMatrix<f64>,
    klp: DMatrix<f64>,
    ktp: DMatrix<f64>,
    ktd: DMatrix<f64>,
    alpha: f64,
    dt: f64,
    q_n: DVector<f64>,
    qd_n: DVector<f64>,
    tau_s_f: DVector<f64>,
}

struct DenseOut {
    tau_task: DVector<f64>,
    f: DVector<f64>,
    tau_c: DVector<f64>,
}

enum Target<'a> {
    Joint(&'a DVector<f64>, &'a DVector<f64>),
    Task(&'a nalgebra::Isometry3<f64>),
}

impl Dense {
    fn start(&mut self, q_s: &DVector<f64>, tau_s: &DVector<f64>) {
        self.q_n = q_s.clone();
        self.qd_n = DVector::zeros(q_s.len());
        self.tau_s_f = tau_s.clone();
    }

    fn step(
        &mut self,
        model: &Model,
        q_s: &DVector<f64>,
        qd_s: &DVector<f64>,
        tau_s: &DVector<f64>,
        target: Target,
    ) -> DenseOut {
        let n = q_s.len();
        let mut data = Data::new(model);
        self.tau_s_f = self.alpha * &self.tau_s_f + (1.0 - self.alpha) * tau_s;
        let g = rnea(
            model,
            &mut data,
            q_s,
            &DVector::zeros(n),
            &DVector::zeros(n),
        )
        .clone();
        let tau_task = match target {
            Target::Joint(q_d, qd_d) => {
                let ks_inv = self.ks.clone().try_inverse().unwrap();
                -&self.kp * (&self.q_n - q_d - ks_inv * &g) - &self.kd * (&self.qd_n - qd_d) + &g
            }
            Target::Task(x_d) => {
                forward_kinematics(model, &mut data, &self.q_n);
                let x_n = frame_placement(model, &data, model.end_frame());
                let mut j = Jacobian::zeros(n);
                frame_jacobian(
                    model,
                    &data,
                    model.end_frame(),
                    ReferenceFrame::LocalWorldAligned,
                    &mut j,
                );
                let r_err = x_n.rotation.to_rotation_matrix()
                    * x_d.rotation.to_rotation_matrix().transpose();
                let rv = r_err.scaled_axis();
                let dp = x_n.translation.vector - x_d.translation.vector;
                let x_e = DVector::from_vec(vec![dp.x, dp.y, dp.z, rv.x, rv.y, rv.z]);
                let jd = DMatrix::from_column_slice(6, n, j.as_slice());
                -jd.transpose() * (&self.ktp * x_e + &self.ktd * (&jd * &self.qd_n)) + &g
            }
        };
        let qdd_n = self.kr.clone().try_inverse().unwrap() * (&tau_task - &self.tau_s_f);
        self.qd_n = &self.qd_n + qdd_n * self.dt;
        self.q_n = &self.q_n + &self.qd_n * self.dt;
        let f = &self.kr * &self.kl * ((&self.qd_n - qd_s) + &self.klp * (&self.q_n - q_s));
        let tau_c = &tau_task + &f;
        DenseOut { tau_task, f, tau_c }
    }
}

fn random_spd(rng: &mut ChaCha8Rng, n: usize, scale: f64) -> DMatrix<f64> {
    let b = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
    (&b * b.transpose() * 0.3 + DMatrix::identity(n, n)) * scale
}

fn random_matrix(rng: &mut ChaCha8Rng, n: usize, scale: f64) -> DMatrix<f64> {
    DMatrix::from_fn(n, n, |i, j| {
        if i == j {
            scale
        } else {
            0.2 * scale * rng.random_range(-1.0..1.0)
        }
    })
}

fn toml_rows(m: &DMatrix<f64>) -> String {
    let rows: Vec<String> = (0..m.nrows())
        .map(|i| {
            format!(
                "[{}]",
                (0..m.ncols())
                    .map(|j| format!("{:e}", m[(i, j)]))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })
        .collect();
    format!("[{}]", rows.join(", "))
}

/// Gen3 config with full random gain matrices, and the matching dense law.
fn random_full_gains(rng: &mut ChaCha8Rng, n: usize) -> (ControllerConfig, Dense) {
    let d = Dense {
        kp: random_spd(rng, n, 20.0),
        kd: random_spd(rng, n, 2.0),
        ks: random_spd(rng, n, 4000.0),
        kr: random_spd(rng, n, 0.3),
        kl: random_matrix(rng, n, 60.0),
        klp: random_matrix(rng, n, 5.0),
        ktp: random_spd(rng, 6, 150.0),
        ktd: random_spd(rng, 6, 30.0),
        alpha: 0.8414,
        dt: 0.001,
        q_n: DVector::zeros(n),
        qd_n: DVector::zeros(n),
        tau_s_f: DVector::zeros(n),
    };
    let toml = format!(
        "[gains]\nkp = {}\nkd = {}\nks = {}\nkr = {}\nkl = {}\nklp = {}\nktp = {}\nktd = {}\n",
        toml_rows(&d.kp),
        toml_rows(&d.kd),
        toml_rows(&d.ks),
        toml_rows(&d.kr),
        toml_rows(&d.kl),
        toml_rows(&d.klp),
        toml_rows(&d.ktp),
        toml_rows(&d.ktd)
    );
    // The TOML round trip prints with {:e}, exact for f64; read back the same numbers.
    (gen3_pure().merged_with_toml(&toml).unwrap(), d)
}

fn random_q(rng: &mut ChaCha8Rng, model: &Model) -> DVector<f64> {
    DVector::from_iterator(
        model.nq(),
        model.joints().iter().map(|j| {
            let (lo, hi) = if j.lower.is_finite() {
                (j.lower, j.upper)
            } else {
                (-3.0, 3.0)
            };
            rng.random_range(lo * 0.9..hi * 0.9)
        }),
    )
}

fn random_vec(rng: &mut ChaCha8Rng, n: usize, scale: f64) -> DVector<f64> {
    DVector::from_fn(n, |_, _| scale * rng.random_range(-1.0..1.0))
}

fn close(what: &str, a: &JointVector, b: &DVector<f64>) {
    let tol = 1e-9 * b.amax().max(1.0);
    assert_close(what, a.as_slice(), b.as_slice(), tol);
}

#[test]
fn joint_and_task_steps_match_the_dense_rederivation() {
    let model = Model::gen3();
    let n = model.nq();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for episode in 0..12 {
        let (cfg, mut dense) = random_full_gains(&mut rng, n);
        let mut ctl = Controller::new(&cfg, model.clone()).unwrap();
        let q0 = random_q(&mut rng, &model);
        let tau0 = random_vec(&mut rng, n, 10.0);
        let zeros = vec![0.0; n];
        ctl.start(&Reading {
            q_s: q0.as_slice(),
            qd_s: &zeros,
            tau_s: tau0.as_slice(),
        })
        .unwrap();
        dense.start(&q0, &tau0);
        let task = episode % 2 == 1;
        let q_d = random_q(&mut rng, &model);
        let qd_d = random_vec(&mut rng, n, 0.5);
        let mut data = Data::new(&model);
        forward_kinematics(&model, &mut data, &random_q(&mut rng, &model));
        let x_d = frame_placement(&model, &data, model.end_frame());
        if task {
            ctl.set_setpoint(&Setpoint::Task {
                position: x_d.translation.vector,
                orientation: *x_d.rotation.quaternion(),
            })
            .unwrap();
        } else {
            ctl.set_setpoint(&Setpoint::Joint {
                q_d: q_d.as_slice(),
                qd_d: Some(qd_d.as_slice()),
            })
            .unwrap();
        }
        for _ in 0..40 {
            let q_s = &q0 + random_vec(&mut rng, n, 0.05);
            let qd_s = random_vec(&mut rng, n, 0.5);
            let tau_s = random_vec(&mut rng, n, 20.0);
            let out = ctl
                .step(&Reading {
                    q_s: q_s.as_slice(),
                    qd_s: qd_s.as_slice(),
                    tau_s: tau_s.as_slice(),
                })
                .unwrap();
            let target = if task {
                Target::Task(&x_d)
            } else {
                Target::Joint(&q_d, &qd_d)
            };
            let d = dense.step(&model, &q_s, &qd_s, &tau_s, target);
            assert_eq!(out.mode, if task { Mode::Task } else { Mode::Joint });
            close("tau_task", &out.tau_task, &d.tau_task);
            close("f", &out.f, &d.f);
            close("tau_c", &out.tau_c, &d.tau_c);
            close("q_n", &out.q_n, &dense.q_n);
            close("qd_n", &out.qd_n, &dense.qd_n);
            close("tau_s_f", &out.tau_s_f, &dense.tau_s_f);
        }
    }
}

#[test]
fn kl_zero_reduces_the_law_to_the_nominal_pd() {
    let model = Model::gen3();
    let n = model.nq();
    let cfg = gen3_pure().merged_with_toml("[gains]\nkl = 0.0\n").unwrap();
    let p = Controller::new(&cfg, model.clone())
        .unwrap()
        .params()
        .clone();
    let mut a = Controller::new(&cfg, model.clone()).unwrap();
    let mut b = Controller::new(&cfg, model.clone()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let q0 = random_q(&mut rng, &model);
    let tau0 = random_vec(&mut rng, n, 5.0);
    for c in [&mut a, &mut b] {
        c.start(&Reading {
            q_s: q0.as_slice(),
            qd_s: &vec![0.0; n],
            tau_s: tau0.as_slice(),
        })
        .unwrap();
        c.set_setpoint(&Setpoint::Joint {
            q_d: random_q(&mut ChaCha8Rng::seed_from_u64(1), &model).as_slice(),
            qd_d: None,
        })
        .unwrap();
    }
    let mut data = Data::new(&model);
    for _ in 0..200 {
        let q_s = &q0 + random_vec(&mut rng, n, 0.05);
        let tau_s = random_vec(&mut rng, n, 20.0);
        // Different velocities and the same positions: with K_l = 0 the
        // velocity reading must not matter at all.
        let (qd_a, qd_b) = (random_vec(&mut rng, n, 1.0), random_vec(&mut rng, n, 1.0));
        let (q_n, qd_n) = (a.state().q_n.clone(), a.state().qd_n.clone());
        let oa = a
            .step(&Reading {
                q_s: q_s.as_slice(),
                qd_s: qd_a.as_slice(),
                tau_s: tau_s.as_slice(),
            })
            .unwrap()
            .clone();
        let ob = b
            .step(&Reading {
                q_s: q_s.as_slice(),
                qd_s: qd_b.as_slice(),
                tau_s: tau_s.as_slice(),
            })
            .unwrap()
            .clone();
        assert!(oa.f.iter().all(|&x| x == 0.0), "f = {}", oa.f);
        assert_eq!(oa.tau_c, oa.tau_task);
        assert_eq!(oa.tau_c, ob.tau_c);
        // τ_c = -K_p (q_n - q_d - K_s⁻¹ g) - K_d q̇_n + g: the nominal PD.
        let g = model::gravity(&model, &mut data, &q_s).clone();
        let pd = -&p.kp * (&q_n - &oa.q_d - &p.ks_inv * &g) - &p.kd * &qd_n + &g;
        close("tau_c vs nominal PD", &oa.tau_c, &pd);
    }
}

#[test]
fn f_stays_zero_at_rest_when_tau_s_is_the_nominal_prediction() {
    let model = Model::gen3();
    let n = model.nq();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut data = Data::new(&model);
    for hold in ["joint", "task"] {
        let cfg = gen3_pure()
            .merged_with_toml(&format!("hold = \"{hold}\"\n"))
            .unwrap();
        let p = Controller::new(&cfg, model.clone())
            .unwrap()
            .params()
            .clone();
        for _ in 0..5 {
            let q_s = random_q(&mut rng, &model);
            let g = model::gravity(&model, &mut data, &q_s).clone();
            // With q_n = q_s, q̇_n = 0 and the hold target, eq. (2) predicts
            // g + K_p K_s⁻¹ g (joint) and eq. (2.1') predicts g (task, x_e = 0).
            let tau_s = if hold == "joint" {
                &g + &p.kp * (&p.ks_inv * &g)
            } else {
                g.clone()
            };
            let zeros = vec![0.0; n];
            let r = Reading {
                q_s: q_s.as_slice(),
                qd_s: &zeros,
                tau_s: tau_s.as_slice(),
            };
            let mut ctl = Controller::new(&cfg, model.clone()).unwrap();
            ctl.start(&r).unwrap();
            for _ in 0..2000 {
                let out = ctl.step(&r).unwrap();
                assert!(out.f.amax() < 1e-9, "{hold}: f = {}", out.f);
                assert!((&out.q_n - &q_s).amax() < 1e-12, "{hold}: q_n drifted");
                assert!(
                    (&out.tau_c - &tau_s).amax() < 1e-9,
                    "{hold}: tau_c = {}",
                    out.tau_c
                );
            }
        }
    }
}

#[test]
fn start_is_continuous_with_a_gravity_compensated_hold() {
    let model = Model::gen3();
    let n = model.nq();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut data = Data::new(&model);
    for hold in ["joint", "task"] {
        let cfg = gen3_pure()
            .merged_with_toml(&format!("hold = \"{hold}\"\n"))
            .unwrap();
        for _ in 0..5 {
            let q_s = random_q(&mut rng, &model);
            let g = model::gravity(&model, &mut data, &q_s).clone();
            let zeros = vec![0.0; n];
            // A robot holding itself up: the sensors read gravity.
            let r = Reading {
                q_s: q_s.as_slice(),
                qd_s: &zeros,
                tau_s: g.as_slice(),
            };
            let mut ctl = Controller::new(&cfg, model.clone()).unwrap();
            ctl.start(&r).unwrap();
            let out = ctl.step(&r).unwrap();
            // Joint hold adds K_p K_s⁻¹ g (0.5 % of g with the Gen3 gains); task hold adds nothing.
            let tol = if hold == "joint" {
                0.006 * g.amax() + 1e-6
            } else {
                1e-6
            };
            assert!(
                (&out.tau_c - &g).amax() <= tol,
                "{hold}: tau_c {} vs g {}",
                out.tau_c,
                g
            );
            if hold == "task" {
                assert!(out.x_e.norm() < 1e-12, "task hold: x_d = FK(q_s)");
            }
        }
    }
}

#[test]
fn restart_reinitialises_from_the_reading_and_holds() {
    let model = Model::gen3();
    let n = model.nq();
    let mut ctl = Controller::new(&gen3_pure(), model.clone()).unwrap();
    let zeros = vec![0.0; n];
    ctl.start(&Reading {
        q_s: &zeros,
        qd_s: &zeros,
        tau_s: &zeros,
    })
    .unwrap();
    ctl.set_setpoint(&Setpoint::Task {
        position: Vector3::new(0.4, 0.0, 0.5),
        orientation: nalgebra::Quaternion::identity(),
    })
    .unwrap();
    for _ in 0..100 {
        ctl.step(&Reading {
            q_s: &zeros,
            qd_s: &zeros,
            tau_s: &zeros,
        })
        .unwrap();
    }
    assert!(ctl.state().qd_n.amax() > 0.0);
    let q_s = vec![0.2; n];
    let tau_s = vec![1.5; n];
    ctl.start(&Reading {
        q_s: &q_s,
        qd_s: &vec![0.1; n],
        tau_s: &tau_s,
    })
    .unwrap();
    assert_eq!(ctl.state().q_n.as_slice(), q_s.as_slice());
    assert!(ctl.state().qd_n.iter().all(|&x| x == 0.0));
    assert_eq!(ctl.state().tau_s_f.as_slice(), tau_s.as_slice());
    assert_eq!(ctl.mode(), Mode::Joint);
    let out = ctl
        .step(&Reading {
            q_s: &q_s,
            qd_s: &zeros,
            tau_s: &tau_s,
        })
        .unwrap();
    assert_eq!(
        out.q_d.as_slice(),
        q_s.as_slice(),
        "holds q_d = q_s after restart"
    );
}
