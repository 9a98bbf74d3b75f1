//! Cross-covariances between a pose and a landmark that share no factor ([`JointCovariance`]).

use super::{Marginals, marginals_keeping, non_finite};
use crate::factors::Var;
use crate::graph::{Problem, Values};
use crate::solve::SolveError;
use crate::solve::linear_system::{Cholesky, LinearSystem};
use std::collections::HashMap;
use std::time::Instant;

/// [`super::marginals`] with the factorization they came from kept, for cross-covariances between a pose and a
/// landmark that share no factor: such a block lies off `L`'s pattern, where the selected inverse has
/// nothing, so [`JointCovariance::cross`] takes `Σ`'s columns by solves instead.
pub struct JointCovariance {
    /// The marginals of the variables asked for.
    pub marginals: Marginals,
    sys: LinearSystem,
    chol: Cholesky,
}

impl JointCovariance {
    /// [`super::marginals`] of `which` at `values` (errors as there), the factor kept.
    pub fn new(
        problem: &Problem,
        values: &Values,
        which: &[Var],
        weights: Option<&[f64]>,
    ) -> Result<Self, SolveError> {
        let t0 = Instant::now();
        let (mut marginals, sys, chol) = marginals_keeping(problem, values, which, weights)?;
        marginals.seconds = t0.elapsed().as_secs_f64();
        Ok(Self {
            marginals,
            sys,
            chol,
        })
    }

    /// For each `(pose, landmark)` of `pairs`, their cross-covariance block `Σ_xm` (rows: the pose's
    /// `x, y, θ`; columns: the landmark's `x, y`; zero where either is held): two solves `Ω z = e` per
    /// distinct landmark (its columns of `Σ`), read at the poses' rows. Errors: a pair naming a variable
    /// the problem does not have, or a non-finite block.
    pub fn cross(
        &mut self,
        problem: &Problem,
        pairs: &[(usize, usize)],
    ) -> Result<Vec<[[f64; 2]; 3]>, SolveError> {
        if let Some(&(i, j)) = pairs
            .iter()
            .find(|&&(i, j)| i >= problem.num_poses() || j >= problem.num_landmarks())
        {
            return Err(SolveError::LinearAlgebra(format!(
                "no cross-covariance for pose {i} and landmark {j}: the problem has no such variable"
            )));
        }
        let layout = &self.sys.layout;
        let mut landmarks: Vec<usize> = pairs.iter().map(|&(_, j)| j).collect();
        landmarks.sort_unstable();
        landmarks.dedup();
        let mut columns: HashMap<usize, [Vec<f64>; 2]> = HashMap::with_capacity(landmarks.len());
        for &j in &landmarks {
            let Some(b) = layout.block(Var::Landmark(j)) else {
                continue;
            };
            let o = layout.offset[b];
            let mut column = |c: usize| {
                let mut z = vec![0.0; layout.n];
                z[o + c] = 1.0;
                self.chol.solve_in_place(&mut z);
                z
            };
            let x = column(0);
            let y = column(1);
            columns.insert(j, [x, y]);
        }
        let mut cross = Vec::with_capacity(pairs.len());
        for &(i, j) in pairs {
            let mut block = [[0.0; 2]; 3];
            let pose = layout.block(Var::Pose(i));
            if let (Some(b), Some(col)) = (pose, columns.get(&j)) {
                let o = layout.offset[b];
                for (r, row) in block.iter_mut().enumerate() {
                    for (c, v) in row.iter_mut().enumerate() {
                        *v = col[c][o + r];
                    }
                }
            }
            if block.iter().flatten().any(|v| !v.is_finite()) {
                let o = pose.map_or(0, |b| layout.offset[b]);
                return Err(non_finite("cross-covariance", problem, &self.sys, o));
            }
            cross.push(block);
        }
        Ok(cross)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::covariance::predicted_covariances;

    /// The cross-covariances taken by solves give each range-bearing sighting's `H = J Σ Jᵀ` as the
    /// selected inverse gives it (pose and landmark share the factor, so their block is on `L`'s pattern),
    /// and a landmark the pose never sees gets a block too.
    #[test]
    fn cross_covariances_by_solves_match_the_selected_inverse() {
        let problem = crate::sim::simulate(crate::sim::World::Lab1, &Default::default()).unwrap();
        let values = &problem.initial;
        let sightings: Vec<(usize, usize, usize)> = (0..problem.factors.len())
            .filter_map(|k| match *problem.factors[k].vars() {
                [Var::Pose(i), Var::Landmark(j)] => Some((k, i, j)),
                _ => None,
            })
            .collect();
        assert!(sightings.len() > 100);
        let which: Vec<Var> = sightings
            .iter()
            .flat_map(|&(_, i, j)| [Var::Pose(i), Var::Landmark(j)])
            .collect();
        let mut joint = JointCovariance::new(&problem, values, &which, None).unwrap();
        let pairs: Vec<(usize, usize)> = sightings.iter().map(|&(_, i, j)| (i, j)).collect();
        let cross = joint.cross(&problem, &pairs).unwrap();
        let h = predicted_covariances(&problem, values, None).unwrap();
        for (&(k, i, j), sxm) in sightings.iter().zip(&cross) {
            let lin = problem.factors[k].linearize(values);
            let (jx, jm) = (&lin.jac[0], &lin.jac[1]);
            let sx = joint.marginals.pose(i).unwrap();
            let sm = joint.marginals.landmark(j).unwrap();
            for r in 0..2 {
                for c in 0..2 {
                    let mut v = 0.0;
                    for a in 0..3 {
                        for b in 0..3 {
                            v += jx[r][a] * sx[a][b] * jx[c][b];
                        }
                    }
                    for a in 0..2 {
                        for b in 0..2 {
                            v += jm[r][a] * sm[a][b] * jm[c][b];
                        }
                    }
                    for a in 0..3 {
                        for b in 0..2 {
                            v += jx[r][a] * sxm[a][b] * jm[c][b] + jx[c][a] * sxm[a][b] * jm[r][b];
                        }
                    }
                    let want = h[k][r][c];
                    assert!(
                        (v - want).abs() <= 1e-9 * want.abs().max(1e-12),
                        "factor {k} ({r},{c}): {v} against {want}"
                    );
                }
            }
        }
        // A pose and a landmark it never sights: off the pattern, still a covariance (Cauchy–Schwarz).
        let (_, pose, _) = sightings[sightings.len() / 2];
        let far = (0..problem.num_landmarks())
            .find(|&j| sightings.iter().all(|&(_, i, l)| i != pose || l != j))
            .unwrap();
        let c = joint.cross(&problem, &[(pose, far)]).unwrap()[0];
        let (px, pm) = (
            joint.marginals.pose(pose).unwrap(),
            joint.marginals.landmark(far).unwrap(),
        );
        assert!(c.iter().flatten().any(|&v| v != 0.0));
        for a in 0..3 {
            for b in 0..2 {
                assert!(c[a][b].powi(2) <= px[a][a] * pm[b][b] * (1.0 + 1e-9));
            }
        }
        assert!(
            joint
                .cross(&problem, &[(0, problem.num_landmarks())])
                .is_err()
        );
    }
}
