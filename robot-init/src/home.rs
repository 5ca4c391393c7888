//! The home pose: given (checked against the limits) or searched (see the
//! crate docs).

use anyhow::{Context, Result, bail};
use model::math::{Jacobian, JointVector};
use model::{
    Data, JointKind, Model, ReferenceFrame, forward_kinematics, frame_jacobian, frame_placement,
    gravity,
};

use crate::{HOME_CANDIDATES, HOME_MARGIN, HOME_SPAN, sig};

/// `given` checked, or the searched pose; rad.
pub(crate) fn home_pose(model: &Model, given: Option<&[f64]>, file: &str) -> Result<Vec<f64>> {
    Ok(match given {
        Some(h) => {
            model.check_vector("--home", h)?;
            for (i, (q, j)) in h.iter().zip(model.joints()).enumerate() {
                if *q < j.lower || *q > j.upper {
                    bail!(
                        "--home[{i}] ({}) = {q} rad: accepted {}..={} (the joint's limits)",
                        j.name,
                        j.lower,
                        j.upper
                    );
                }
            }
            h.to_vec()
        }
        None => search_home(model).with_context(|| format!("{file}: no home pose found"))?,
    })
}

/// Radical inverse of `i` in base `b` (the Halton sequence).
fn halton(mut i: usize, b: usize) -> f64 {
    let (mut f, mut r) = (1.0, 0.0);
    while i > 0 {
        f /= b as f64;
        r += f * (i % b) as f64;
        i /= b;
    }
    r
}

const PRIMES: [usize; 16] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53];

/// The home pose search of the module docs.
fn search_home(model: &Model) -> Result<Vec<f64>> {
    let n = model.nq();
    let mut data = Data::new(model);
    let frame = model.end_frame();
    let mut jac = Jacobian::zeros(n);
    let base_z = 0.0;
    let ranges: Vec<(f64, f64)> = model
        .joints()
        .iter()
        .map(|j| {
            let (lo, hi) = match j.kind {
                JointKind::Continuous => (-std::f64::consts::PI, std::f64::consts::PI),
                _ => (j.lower, j.upper),
            };
            let mid = 0.5 * (lo + hi);
            let half = (0.5 * (hi - lo) - HOME_MARGIN).clamp(0.0, HOME_SPAN);
            (mid - half, mid + half)
        })
        .collect();
    let mut best: Option<(f64, Vec<f64>)> = None;
    for k in 1..=HOME_CANDIDATES {
        let q: Vec<f64> = (0..n)
            .map(|i| {
                let (lo, hi) = ranges[i];
                lo + (hi - lo) * halton(k, PRIMES[i % PRIMES.len()])
            })
            .collect();
        let qv = JointVector::from_column_slice(&q);
        forward_kinematics(model, &mut data, &qv);
        let p = frame_placement(model, &data, frame).translation.vector;
        if p.z <= base_z + 0.05 {
            continue;
        }
        let g = gravity(model, &mut data, &qv).clone();
        if (0..n).any(|i| g[i].abs() > 0.5 * model.joints()[i].effort) {
            continue;
        }
        forward_kinematics(model, &mut data, &qv);
        frame_jacobian(
            model,
            &data,
            frame,
            ReferenceFrame::LocalWorldAligned,
            &mut jac,
        );
        // Volume of the velocity ellipsoid: √det(J Jᵀ) for a redundant
        // arm, √det(Jᵀ J) (the product of the singular values) otherwise.
        let w = if n > 6 {
            (&jac * jac.transpose()).determinant()
        } else {
            (jac.transpose() * &jac).determinant()
        };
        let w = w.max(0.0).sqrt();
        if best.as_ref().is_none_or(|(bw, _)| w > *bw) {
            best = Some((w, q));
        }
    }
    match best {
        Some((w, q)) if w > 1e-6 => Ok(q.iter().map(|v| sig(*v, 3)).collect()),
        _ => bail!(
            "none of {HOME_CANDIDATES} poses inside the limits has the end frame above the base, gravity within half the effort limits and a non-singular Jacobian: accepted --home Q"
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::halton;

    #[test]
    fn halton_is_the_radical_inverse() {
        assert_eq!(halton(1, 2), 0.5);
        assert_eq!(halton(3, 2), 0.75);
        assert_eq!(halton(5, 3), 2.0 / 3.0 + 1.0 / 9.0);
        assert_eq!(halton(0, 7), 0.0);
    }
}
