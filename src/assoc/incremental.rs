//! The front end's incremental estimate ([`Front`]'s other half): each new pose predicted from the file's
//! odometry with its covariance propagated, corrected by the sightings just paired, and, every few poses or
//! at a loop closure, the graph so far solved and the marginals refreshed by selected inversion. The gates
//! of [`super::front`] read the poses and marginals these keep.

use super::dense::{self, M3, inv2};
use super::front::Front;
use super::innovation;
use crate::factors::{Factor, Var};
use crate::graph::{Origin, Problem, Values};
use crate::solve::covariance::marginals;
use crate::solve::{self, Algorithm, Options};

/// Settings of the solves during the front end: warm-started Levenberg-Marquardt, a few iterations.
fn incremental_options() -> Options {
    Options {
        algorithm: Algorithm::LevenbergMarquardt,
        max_iterations: 3,
        relative_decrease: 1e-3,
        ..Options::default()
    }
}

impl<'a> Front<'a> {
    /// Predict pose `t` from pose `t − 1` by the file's relative motion, and propagate the covariance.
    pub(super) fn advance(&mut self, t: usize) {
        let init = &self.base.initial.poses;
        let rel = init[t - 1].between(&init[t]);
        self.values.poses[t] = self.values.poses[t - 1].compose(&rel);
        let Some(k) = self.link[t] else {
            return;
        };
        let f = &self.base.factors[k];
        let lin = f.linearize(&self.values);
        let (ia, ib) = if lin.vars[0] == Var::Pose(t - 1) {
            (0, 1)
        } else {
            (1, 0)
        };
        let (j1, j2) = (lin.jac[ia], lin.jac[ib]);
        let Some(j2i) = dense::inv3(&j2) else {
            return;
        };
        let mut inner = f.information().inverse();
        let prop = mul3(&mul3(&j1, &self.pose_cov), &transpose3(&j1));
        for r in 0..3 {
            for c in 0..3 {
                inner[r][c] += prop[r][c];
            }
        }
        let s = mul3(&mul3(&j2i, &inner), &transpose3(&j2i));
        if s.iter().flatten().all(|v| v.is_finite()) {
            self.pose_cov = s;
        }
    }

    /// Gauss-Newton on pose `t` alone: its prediction (covariance `pose_cov`) and the paired sightings.
    pub(super) fn update_pose(&mut self, t: usize, matched: &[(usize, usize)]) {
        if matched.is_empty() {
            return;
        }
        let mut prior = self.pose_cov;
        for (d, row) in prior.iter_mut().enumerate() {
            row[d] += 1e-12;
        }
        let Some(prior_info) = dense::inv3(&prior) else {
            return;
        };
        let x0 = self.values.poses[t];
        for _ in 0..3 {
            let x = self.values.poses[t];
            let dx = [
                x.x - x0.x,
                x.y - x0.y,
                crate::geometry::normalize_angle(x.theta - x0.theta),
            ];
            let mut h = prior_info;
            let mut g = [0.0; 3];
            for r in 0..3 {
                for c in 0..3 {
                    g[r] += prior_info[r][c] * dx[c];
                }
            }
            for &(i, j) in matched {
                let inn = innovation(
                    &self.sightings.list[i].factor,
                    j,
                    &self.values,
                    &self.landmark_cov[j],
                );
                let Some(ri) = inv2(&inn.r) else { continue };
                for a in 0..3 {
                    for b in 0..3 {
                        let mut v = 0.0;
                        for p in 0..2 {
                            for q in 0..2 {
                                v += inn.jx[p][a] * ri[p][q] * inn.jx[q][b];
                            }
                        }
                        h[a][b] += v;
                    }
                    for p in 0..2 {
                        for q in 0..2 {
                            g[a] += inn.jx[p][a] * ri[p][q] * inn.e[q];
                        }
                    }
                }
            }
            let Some(hi) = dense::inv3(&h) else { return };
            let mut step = [0.0; 3];
            for r in 0..3 {
                for c in 0..3 {
                    step[r] -= hi[r][c] * g[c];
                }
            }
            if !step.iter().all(|s| s.is_finite()) {
                return;
            }
            self.values.poses[t] = x.oplus(&step);
            // The covariance is not shrunk to `hi`: the landmarks' errors are correlated with the pose's
            // (they were placed from the poses before it), so treating them as independent news would count
            // the same information again at every pose; the prediction's covariance, reset by the next
            // solve's marginal, stays conservative. Measured on lab1, seeds 1–20: 8 duplicates with it
            // shrunk, 1 without (before the two gates).
            let _ = hi;
        }
    }

    /// The graph of poses `0..=t` with the sightings associated so far.
    fn prefix(&self, t: usize) -> Problem {
        let mut factors: Vec<Factor> = self
            .by_pose
            .iter()
            .take_while(|(latest, _)| *latest <= t)
            .map(|&(_, k)| self.base.factors[k].clone())
            .collect();
        factors.extend(self.sighting_factors());
        let mut fixed = self.base.fixed.clone();
        fixed.resize(self.base.num_poses(), false);
        fixed.truncate(t + 1);
        Problem {
            name: self.base.name.clone(),
            origin: Origin::default(),
            initial: Values {
                poses: self.values.poses[..=t].to_vec(),
                landmarks: self.values.landmarks.clone(),
                biases: self.values.biases.clone(),
            },
            pose_ids: self.base.pose_ids.iter().take(t + 1).copied().collect(),
            landmark_ids: (0..self.values.landmarks.len() as i64).collect(),
            bias_names: self.base.bias_names.clone(),
            fixed,
            factors,
            truth: None,
            pose_times: Vec::new(),
        }
    }

    /// One factor per associated sighting, in input order.
    fn sighting_factors(&self) -> impl Iterator<Item = Factor> + '_ {
        self.sightings
            .list
            .iter()
            .zip(&self.assign)
            .filter_map(|(s, a)| {
                a.map(|j| {
                    let mut f = s.factor.clone();
                    f.set_vars(&[s.pose(), j]);
                    f
                })
            })
    }

    /// Solve the graph so far and refresh the marginals of pose `t` and of every landmark.
    pub(super) fn resolve(&mut self, t: usize, last: bool) {
        let p = self.prefix(t);
        self.report.incremental_solves += 1;
        let Ok(sol) = solve::solve(&p, &incremental_options()) else {
            // A solve that fails (a part not yet tied down) leaves the prediction as it was.
            if last {
                let sx = self.pose_cov;
                self.retry_pending(|_| Some(sx), true);
            }
            return;
        };
        self.values.poses[..=t].copy_from_slice(&sol.values.poses);
        self.values.landmarks = sol.values.landmarks.clone();
        self.values.biases = sol.values.biases.clone();
        let mut which: Vec<Var> = std::iter::once(Var::Pose(t))
            .chain((0..p.num_landmarks()).map(Var::Landmark))
            .collect();
        which.extend(
            self.pending
                .iter()
                .map(|&i| Var::Pose(self.sightings.list[i].pose())),
        );
        if let Ok(m) = marginals(&p, &sol.values, &which, None) {
            if let Some(c) = m.pose(t) {
                self.pose_cov = c;
            }
            for j in 0..p.num_landmarks() {
                if let Some(c) = m.landmark(j) {
                    self.landmark_cov[j] = c;
                }
            }
            self.retry_pending(|i| m.pose(i), last);
        } else if last {
            let sx = self.pose_cov;
            self.retry_pending(|_| Some(sx), true);
        }
    }
}

fn mul3(a: &M3, b: &M3) -> M3 {
    let mut o = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            o[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    o
}

fn transpose3(a: &M3) -> M3 {
    let mut o = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            o[i][j] = a[j][i];
        }
    }
    o
}
