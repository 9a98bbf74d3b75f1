//! Thrun's GraphSLAM (*Probabilistic Robotics*, ch. 11, tables 11.1–11.5), step by step.
//!
//! 1. **initialize** (table 11.1): the initial estimate — dead reckoning for the poses, landmarks from their
//!    first sighting. Readers and the simulator put it in [`Problem::initial`](crate::graph::Problem).
//! 2. **linearize** (table 11.2): every factor adds `JᵀWJ` to `Ω` and `−JᵀWe` to `ξ`. We keep `ξ` relative to
//!    the current estimate (the book's `ξ` minus `Ωμ`): the algebra below is unchanged, the result is the step
//!    `δ = μ_new − μ`, and the rounding error no longer grows with the size of the coordinates.
//! 3. **reduce** (table 11.3): for each landmark `m`, seen from the poses `τ(m)`,
//!    `Ω̃ ← Ω̃ − Ω_{τ,m} Ω_{m,m}⁻¹ Ω_{m,τ}` and `ξ̃ ← ξ̃ − Ω_{τ,m} Ω_{m,m}⁻¹ ξ_m`: the Schur complement of the
//!    2×2 landmark blocks, leaving a system over the poses only.
//! 4. **solve** (table 11.4): `δx = Ω̃⁻¹ ξ̃` for the poses, then **recover** each landmark,
//!    `δm = Ω_{m,m}⁻¹ (ξ_m − Ω_{m,τ} δx_τ)`.
//! 5. Repeat from 2 until the state stops changing (table 11.5, `GraphSLAM_known_correspondence`).
//!
//! Steps 3 and 4 are a linear solver ([`Schur`], chosen by [`LinearSolver::Schur`](super::LinearSolver)),
//! so every method can use them: Levenberg-Marquardt damps the full `Ω`'s diagonal before the reduction, and
//! dogleg takes its Gauss-Newton part from here. `--algorithm graphslam` is Gauss-Newton with this solver
//! and the lab's state-change test; its iterates are those of Gauss-Newton on the full system (a test checks
//! it to 1e-9). What the reduction changes is the size of the system factored: poses only, with the landmark
//! elimination done block by block.

use super::SolveError;
use super::linear_solver::SparseSolver;
use super::linear_system::{BlockMatrix, Cholesky, LinearSystem};
use crate::factors::noise::invert_small;
use crate::graph::Problem;
use std::collections::BTreeSet;

type M3 = [[f64; 3]; 3];

/// One landmark's place in the full and the reduced system.
struct LandmarkElimination {
    /// The landmark's block in the full system.
    block: usize,
    /// Its diagonal pair in the full `Ω`.
    diag: (usize, bool),
    /// For every pose block `p` that observes it: `(p, pair of (p, m) in the full Ω)`.
    observers: Vec<(usize, (usize, bool))>,
    /// For observers `a ≤ b` (indices into `observers`), the pair `(p_a, p_b)` in the reduced `Ω̃`.
    reduced_pairs: Vec<(usize, usize, (usize, bool))>,
    /// From the last reduction: `Ω_mm⁻¹`, and for every observer `p` the gain `Ω_pm Ω_mm⁻¹` and `Ω_pm`.
    inverse: M3,
    gains: Vec<(M3, M3)>,
}

/// The reduced pose system and the bookkeeping of the landmark elimination, built once per problem.
pub struct Reduction {
    /// The reduced pose system `Ω̃`: the Schur complement of the landmark blocks, over the pose and bias blocks.
    pub reduced: BlockMatrix,
    /// The reduced right-hand side `ξ̃ = ξ_τ − Ω_{τ,m} Ω_{m,m}⁻¹ ξ_m` over the pose and bias scalars.
    pub xi: Vec<f64>,
    /// Full pose-pose pairs and their reduced counterparts.
    pose_pairs: Vec<((usize, bool), (usize, bool))>,
    landmarks: Vec<LandmarkElimination>,
    num_pose_scalars: usize,
}

impl Reduction {
    /// The pattern of the reduced system for `full`'s layout (poses linked through a shared landmark).
    pub fn new(full: &LinearSystem) -> Self {
        let layout = &full.layout;
        let np = layout.num_pose_blocks;
        let mut observers: Vec<BTreeSet<usize>> =
            vec![BTreeSet::new(); layout.block_var.len() - np];
        let mut pose_pairs_full = Vec::new();
        for (r, c) in full.omega.block_pairs() {
            if r >= np && c < np {
                observers[r - np].insert(c);
            } else if r < np && r != c {
                pose_pairs_full.push((r, c));
            }
        }
        let mut pairs: Vec<(usize, usize)> = pose_pairs_full.clone();
        for obs in &observers {
            let v: Vec<_> = obs.iter().copied().collect();
            for (k, &a) in v.iter().enumerate() {
                for &b in &v[k + 1..] {
                    pairs.push((a, b));
                }
            }
        }
        let dims: Vec<usize> = (0..np).map(|b| layout.dim(b)).collect();
        let reduced = BlockMatrix::new(&dims, &layout.offset[..np], pairs);
        let mut pose_pairs = Vec::new();
        for b in 0..np {
            pose_pairs.push((
                full.omega.pair(b, b).expect("diag"),
                reduced.pair(b, b).expect("diag"),
            ));
        }
        for (r, c) in pose_pairs_full {
            pose_pairs.push((
                full.omega.pair(r, c).expect("stored"),
                reduced.pair(r, c).expect("added"),
            ));
        }
        let landmarks = observers
            .iter()
            .enumerate()
            .map(|(k, obs)| {
                let block = np + k;
                let obs: Vec<usize> = obs.iter().copied().collect();
                let mut reduced_pairs = Vec::new();
                for a in 0..obs.len() {
                    for b in a..obs.len() {
                        reduced_pairs.push((a, b, reduced.pair(obs[a], obs[b]).expect("added")));
                    }
                }
                LandmarkElimination {
                    block,
                    diag: full.omega.pair(block, block).expect("diag"),
                    observers: obs
                        .iter()
                        .map(|&p| (p, full.omega.pair(p, block).expect("stored")))
                        .collect(),
                    reduced_pairs,
                    inverse: [[0.0; 3]; 3],
                    gains: vec![([[0.0; 3]; 3], [[0.0; 3]; 3]); obs.len()],
                }
            })
            .collect();
        let num_pose_scalars = layout.offset.get(np).copied().unwrap_or(layout.n);
        Self {
            reduced,
            xi: vec![0.0; num_pose_scalars],
            pose_pairs,
            landmarks,
            num_pose_scalars,
        }
    }
}

fn mul(a: &M3, b: &M3, n: usize, k: usize, m: usize) -> M3 {
    let mut c = [[0.0; 3]; 3];
    for i in 0..n {
        for j in 0..m {
            c[i][j] = (0..k).map(|l| a[i][l] * b[l][j]).sum();
        }
    }
    c
}

fn transpose(a: &M3) -> M3 {
    let mut t = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            t[i][j] = a[j][i];
        }
    }
    t
}

/// The landmark block `Ω_mm⁻¹`, or the error naming the landmark when it is not determined.
fn landmark_inverse(
    full: &LinearSystem,
    problem: &Problem,
    le: &LandmarkElimination,
) -> Result<M3, SolveError> {
    let omm = full.omega.get_block(le.diag);
    let det = omm[0][0] * omm[1][1] - omm[0][1] * omm[1][0];
    let scale = omm[0][0].abs().max(omm[1][1].abs());
    if det.is_nan() || det <= 1e-14 * scale * scale {
        let var = full.layout.block_var[le.block];
        let coordinate = if omm[0][0] > 0.0 { 1 } else { 0 };
        return Err(SolveError::Singular {
            variable: problem.describe(var),
            coordinate,
        });
    }
    Ok(invert_small(2, &omm))
}

/// Table 11.3, the matrix part: eliminate the landmarks from `Ω`, giving `Ω̃` over the poses, and keep each
/// landmark's `Ω_mm⁻¹` and gains `Ω_pm Ω_mm⁻¹` for reducing `ξ` ([`graphslam_solve`]) and for [`recover`].
pub fn graphslam_reduce(
    full: &LinearSystem,
    red: &mut Reduction,
    problem: &Problem,
) -> Result<(), SolveError> {
    red.reduced.zero();
    for &(f, r) in &red.pose_pairs {
        red.reduced.add_block(r, &full.omega.get_block(f));
    }
    let layout = &full.layout;
    for le in &mut red.landmarks {
        le.inverse = landmark_inverse(full, problem, le)?;
        for (gain, &(p, pair)) in le.gains.iter_mut().zip(&le.observers) {
            let opm = full.omega.get_block(pair);
            *gain = (mul(&opm, &le.inverse, layout.dim(p), 2, 2), opm);
        }
        for &(ia, ib, pair) in &le.reduced_pairs {
            let (pa, pb) = (le.observers[ia].0, le.observers[ib].0);
            // −Ω_{pa,m} Ω_mm⁻¹ Ω_{m,pb}; `pair` stores (pa, pb) and add_block handles orientation.
            let s = mul(
                &le.gains[ia].0,
                &transpose(&le.gains[ib].1),
                layout.dim(pa),
                2,
                layout.dim(pb),
            );
            red.reduced.add_block(pair, &s.map(|row| row.map(|v| -v)));
        }
    }
    Ok(())
}

/// Table 11.3's `ξ̃ = ξ_x − Σ_m Ω_{τ,m} Ω_mm⁻¹ ξ_m`, then table 11.4: `δx = Ω̃⁻¹ ξ̃` for the poses, with the
/// factorization of the last [`graphslam_reduce`].
pub fn graphslam_solve(
    full: &LinearSystem,
    xi: &[f64],
    red: &mut Reduction,
    chol: &mut Cholesky,
) -> Vec<f64> {
    red.xi.copy_from_slice(&xi[..red.num_pose_scalars]);
    let off = &full.layout.offset;
    for le in &red.landmarks {
        let om = off[le.block];
        let xim = [xi[om], xi[om + 1]];
        for (&(p, _), (a, _)) in le.observers.iter().zip(&le.gains) {
            let o = off[p];
            for i in 0..full.layout.dim(p) {
                red.xi[o + i] -= a[i][0] * xim[0] + a[i][1] * xim[1];
            }
        }
    }
    let mut dx = red.xi.clone();
    chol.solve_in_place(&mut dx);
    dx
}

/// Table 11.4's recovery: each landmark from its own block, `δm = Ω_mm⁻¹ (ξ_m − Ω_{m,τ} δx_τ)`. Returns the
/// full step (poses `dx` first).
pub fn recover(full: &LinearSystem, xi: &[f64], red: &Reduction, dx: &[f64]) -> Vec<f64> {
    let mut delta = vec![0.0; full.layout.n];
    delta[..dx.len()].copy_from_slice(dx);
    let off = &full.layout.offset;
    for le in &red.landmarks {
        let inv = &le.inverse;
        let om = off[le.block];
        let mut r = [xi[om], xi[om + 1]];
        for (&(p, _), (_, opm)) in le.observers.iter().zip(&le.gains) {
            // Ω_mp δx_p = (Ω_pm)ᵀ δx_p
            let o = off[p];
            for i in 0..full.layout.dim(p) {
                r[0] -= opm[i][0] * dx[o + i];
                r[1] -= opm[i][1] * dx[o + i];
            }
        }
        delta[om] = inv[0][0] * r[0] + inv[0][1] * r[1];
        delta[om + 1] = inv[1][0] * r[0] + inv[1][1] * r[1];
    }
    delta
}

/// Thrun's reduce → solve → recover as a [`SparseSolver`]: the symbolic Cholesky of the reduced pose system
/// is analysed once; with every pose held only the landmarks' own blocks remain.
pub struct Schur {
    red: Reduction,
    chol: Option<Cholesky>,
}

impl Schur {
    /// The reduction's pattern and the symbolic Cholesky of the reduced system, for `full`'s layout.
    pub fn new(full: &LinearSystem) -> Result<Self, SolveError> {
        let red = Reduction::new(full);
        let chol = if red.num_pose_scalars > 0 {
            Some(Cholesky::new(&red.reduced)?)
        } else {
            None
        };
        Ok(Self { red, chol })
    }
}

impl SparseSolver for Schur {
    fn factorize(&mut self, sys: &mut LinearSystem, problem: &Problem) -> Result<(), SolveError> {
        graphslam_reduce(sys, &mut self.red, problem)?;
        match self.chol.as_mut() {
            Some(c) => c
                .factorize(&self.red.reduced)
                .map_err(|s| sys.singular(problem, s)),
            None => Ok(()),
        }
    }

    fn solve(&mut self, sys: &LinearSystem, rhs: &[f64]) -> Vec<f64> {
        let dx = match self.chol.as_mut() {
            Some(c) => graphslam_solve(sys, rhs, &mut self.red, c),
            None => Vec::new(),
        };
        recover(sys, rhs, &self.red, &dx)
    }
}
