//! Joint compatibility branch and bound (J. Neira, J. D. Tardós, "Data association in stochastic mapping
//! using the joint compatibility test", IEEE Trans. Robotics and Automation 17(6), 2001).
//!
//! The sightings of one pose share that pose's error, so their innovations are correlated: for a hypothesis
//! `H` pairing `k` sightings with distinct landmarks, the stacked innovation `ν_H` has covariance
//!
//! ```text
//! S_H = J_H Σx J_Hᵀ + diag(Jm,i Σm,i Jm,iᵀ + Q_i)        (J_H: the pose Jacobians stacked, 2k × 3)
//! ```
//!
//! and `H` is jointly compatible when `ν_Hᵀ S_H⁻¹ ν_H ≤ χ²₂ₖ` (at [`Problem::confidence`]). The search
//! visits sightings in turn, each paired with one of its individually compatible landmarks (nearest
//! first) or with none, keeps the jointly compatible hypothesis with the most pairs (ties: the smaller
//! joint distance), and prunes a branch that cannot beat the best even if every remaining sighting pairs.

use super::dense::{Sym, chi2_quantile};
use super::{Candidate, Innovation};

/// One pose's search.
pub struct Problem<'a> {
    /// Per sighting, its individually compatible landmarks with their innovations.
    pub candidates: &'a [Vec<(Candidate, Innovation)>],
    /// The pose's covariance `Σx` (x, y, θ), shared by every sighting of the pose.
    pub pose_cov: &'a [[f64; 3]; 3],
    /// The joint gate's probability: `k` pairs pass when their joint distance is within χ²₂ₖ at this.
    pub confidence: f64,
    /// The search stops after this many hypotheses (the best so far is kept).
    pub max_nodes: usize,
}

struct Search<'a, 'b> {
    p: &'b Problem<'a>,
    /// Current hypothesis: candidate index per sighting so far.
    hyp: Vec<Option<usize>>,
    best: Vec<Option<usize>>,
    best_pairs: usize,
    best_d2: f64,
    nodes: usize,
}

impl Problem<'_> {
    /// The landmark of each sighting (`None`: a new landmark).
    pub fn solve(&self) -> Vec<Option<usize>> {
        let n = self.candidates.len();
        let mut s = Search {
            p: self,
            hyp: Vec::with_capacity(n),
            best: vec![None; n],
            best_pairs: 0,
            best_d2: f64::INFINITY,
            nodes: 0,
        };
        s.branch(0);
        s.best
            .iter()
            .enumerate()
            .map(|(i, c)| c.map(|c| self.candidates[i][c].0.landmark))
            .collect()
    }

    /// The joint distance of a hypothesis (infinity when `S_H` is not positive definite).
    fn joint_d2(&self, hyp: &[Option<usize>]) -> f64 {
        let pairs: Vec<&Innovation> = hyp
            .iter()
            .enumerate()
            .filter_map(|(i, c)| c.map(|c| &self.candidates[i][c].1))
            .collect();
        let k = pairs.len();
        let mut s = Sym::zeros(2 * k);
        let mut v = vec![0.0; 2 * k];
        let sx = self.pose_cov;
        for (a, pa) in pairs.iter().enumerate() {
            v[2 * a] = pa.e[0];
            v[2 * a + 1] = pa.e[1];
            for (b, pb) in pairs.iter().enumerate() {
                for r in 0..2 {
                    for c in 0..2 {
                        let mut x = 0.0;
                        for i in 0..3 {
                            for j in 0..3 {
                                x += pa.jx[r][i] * sx[i][j] * pb.jx[c][j];
                            }
                        }
                        if a == b {
                            x += pa.r[r][c];
                        }
                        *s.at(2 * a + r, 2 * b + c) = x;
                    }
                }
            }
        }
        s.mahalanobis2(&v)
    }
}

impl Search<'_, '_> {
    fn pairs(&self) -> usize {
        self.hyp.iter().filter(|c| c.is_some()).count()
    }

    fn branch(&mut self, i: usize) {
        self.nodes += 1;
        let n = self.p.candidates.len();
        if i == n {
            let pairs = self.pairs();
            let d2 = if pairs == 0 {
                0.0
            } else {
                self.p.joint_d2(&self.hyp)
            };
            if pairs > self.best_pairs || (pairs == self.best_pairs && d2 < self.best_d2) {
                self.best_pairs = pairs;
                self.best_d2 = d2;
                self.best = self.hyp.clone();
            }
            return;
        }
        // Every remaining sighting with a candidate might still pair.
        let possible = |from: usize| {
            self.p.candidates[from..]
                .iter()
                .filter(|c| !c.is_empty())
                .count()
        };
        for c in 0..self.p.candidates[i].len() {
            if self.nodes >= self.p.max_nodes {
                return;
            }
            let j = self.p.candidates[i][c].0.landmark;
            let taken = self
                .hyp
                .iter()
                .enumerate()
                .any(|(s, h)| h.is_some_and(|h| self.p.candidates[s][h].0.landmark == j));
            if taken || self.pairs() + possible(i) < self.best_pairs {
                continue;
            }
            self.hyp.push(Some(c));
            let k = self.pairs();
            if self.p.joint_d2(&self.hyp) <= chi2_quantile(2 * k, self.p.confidence) {
                self.branch(i + 1);
            }
            self.hyp.pop();
        }
        // Leave sighting i unpaired, if the rest can still match the best.
        if self.nodes < self.p.max_nodes && self.pairs() + possible(i + 1) >= self.best_pairs {
            self.hyp.push(None);
            self.branch(i + 1);
            self.hyp.pop();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inn(e: [f64; 2]) -> Innovation {
        Innovation {
            e,
            jx: [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0; 3]],
            r: [[0.01, 0.0], [0.0, 0.01]],
        }
    }

    #[test]
    fn a_shared_pose_error_picks_the_consistent_pairing() {
        // Two sightings, each compatible with two landmarks on their own. The pose is uncertain in x, so a
        // common shift explains both sightings only with the crossed pairing (both innovations +0.8 in x);
        // nearest neighbour would take 0.3 and −0.5, which disagree about the shift.
        let pose_cov = [[1.0, 0.0, 0.0], [0.0, 0.0001, 0.0], [0.0, 0.0, 0.0001]];
        let c = |landmark, e: [f64; 2]| {
            (
                Candidate {
                    landmark,
                    d2: e[0] * e[0] / 1.01 + e[1] * e[1] / 0.0101,
                },
                inn(e),
            )
        };
        let cands = vec![
            vec![c(0, [0.3, 0.0]), c(1, [0.8, 0.0])],
            vec![c(2, [-0.5, 0.0]), c(3, [0.8, 0.0])],
        ];
        let p = Problem {
            candidates: &cands,
            pose_cov: &pose_cov,
            confidence: 0.99,
            max_nodes: 1000,
        };
        assert_eq!(p.solve(), vec![Some(1), Some(3)]);
    }
}
