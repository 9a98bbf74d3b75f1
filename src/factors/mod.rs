//! Measurement models: one file each, with the math in its doc comment.
//!
//! Every factor turns the current estimate into a residual `e` (measurement prediction minus measurement, angles
//! normalised) and its Jacobians with respect to the variables it touches (one to [`MAX_VARS`]). The solvers see
//! only [`Linearized`]: `e`, the Jacobian blocks, and the information matrix `Ω`. Factors live in the [`Factor`]
//! enum so the linearization loop is monomorphic (no `Box<dyn>` per factor).
//!
//! A kind is declared in one place: its file implements [`Model`] (name, variables, residual, Jacobians, g2o
//! tags and field layout, initialisation hints), and one line of the `factor_kinds!` list below adds it to
//! [`FactorKind`] and [`Factor`]. The builder, the g2o reader and writer and the initialiser read only
//! [`Model`], so a new kind needs no edit elsewhere.
//!
//! State increments are additive on `(x, y, θ)` and on landmark `(x, y)` (g2o's `VertexSE2`/`VertexPointXY`
//! parameterisation), so Jacobians are plain partial derivatives, checked against central differences in each
//! file's tests.

pub mod model;
pub mod noise;

pub use model::{G2oLayout, LandmarkHint, Model, PoseHint, VarKind, VarList};
pub use noise::{Information, RobustKernel};

use crate::graph::Values;

/// A variable a factor depends on: an index into [`Values::poses`], [`Values::landmarks`] or
/// [`Values::biases`] (a sensor's constant offset, estimated with the map).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Var {
    /// A pose `(x, y, θ)`: an index into [`Values::poses`].
    Pose(usize),
    /// A landmark `(x, y)`: an index into [`Values::landmarks`].
    Landmark(usize),
    /// A scalar sensor calibration (offset or scale): an index into [`Values::biases`].
    Bias(usize),
}

/// The most variables one factor touches.
pub const MAX_VARS: usize = 4;

impl Var {
    /// Number of scalar unknowns of this variable.
    pub const fn dim(&self) -> usize {
        match self {
            Var::Pose(_) => 3,
            Var::Landmark(_) => 2,
            Var::Bias(_) => 1,
        }
    }
}

/// One factor linearized at the current estimate: `e(x ⊕ δ) ≈ e + Σ_v J_v δ_v`.
#[derive(Debug, Clone, Copy)]
pub struct Linearized {
    /// Residual dimension (1..=3).
    pub dim: usize,
    /// The residual `e`; entries past `dim` are zero.
    pub e: [f64; 3],
    /// How many entries of `vars` and `jac` are used (1..=[`MAX_VARS`]).
    pub nvars: usize,
    /// The variables the residual depends on; entries past `nvars` are filler.
    pub vars: [Var; MAX_VARS],
    /// `jac[v][row][col] = ∂e_row / ∂(vars[v])_col`.
    pub jac: [[[f64; 3]; 3]; MAX_VARS],
}

impl Linearized {
    pub(crate) fn unary(dim: usize, e: [f64; 3], v: Var, j: [[f64; 3]; 3]) -> Self {
        Self::from_parts(dim, e, &[v], &[j])
    }
    pub(crate) fn binary(dim: usize, e: [f64; 3], v: [Var; 2], j: [[[f64; 3]; 3]; 2]) -> Self {
        Self::from_parts(dim, e, &v, &j)
    }
    /// `vars.len()` variables with their Jacobians (extra Jacobian entries are ignored).
    pub(crate) fn from_parts(dim: usize, e: [f64; 3], vars: &[Var], jac: &[[[f64; 3]; 3]]) -> Self {
        let mut out = Self {
            dim,
            e,
            nvars: vars.len(),
            vars: [vars[0]; MAX_VARS],
            jac: [[[0.0; 3]; 3]; MAX_VARS],
        };
        out.vars[..vars.len()].copy_from_slice(vars);
        out.jac[..vars.len()].copy_from_slice(&jac[..vars.len()]);
        out
    }
}

/// The most pairs `(v, u)`, `v ≤ u`, of one factor's variables.
pub const MAX_PAIRS: usize = MAX_VARS * (MAX_VARS + 1) / 2;

/// A factor's residual curvature weighted by `q`, `Σ_k q_k ∂²e_k / ∂x_v ∂x_u`, the term Gauss-Newton drops
/// from the Hessian of `½ eᵀΩe` (with `q = Ωe`); Newton's step keeps it where residuals stay large.
/// `blocks[pair(v, u, nvars)]` for `v ≤ u` in [`Linearized::vars`] order, rows of `v`, columns of `u`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Curvature {
    /// One 3×3 block per pair (entries past the variables' dimensions zero).
    pub blocks: [[[f64; 3]; 3]; MAX_PAIRS],
}

impl Curvature {
    /// The index of pair `(v, u)`, `v ≤ u < nvars`, in the order `(0,0), (0,1), …, (0,n−1), (1,1), …`.
    pub const fn pair(v: usize, u: usize, nvars: usize) -> usize {
        v * nvars - v * (v + 1) / 2 + u
    }
}

/// The curvature of `e = A(φ) d − c`, `A(φ) = Rᵀ(φ)`, `φ = θ + φ₀`, `d = p − t`, for a pose `(t, θ)` (variable 0)
/// and a point `p` (the first two coordinates of variable 1), the residual's first two rows; `A''= −A`, and
/// `e` is linear in `t` and `p`:
///
/// ```text
/// ∂²e/∂θ² = −A d      ∂²e/∂θ∂t = −A'      ∂²e/∂θ∂p = A'      (all others 0)
/// ```
///
/// so with `q` on those two rows, `Σ q_k ∂²e_k` has `−qᵀA d` at `(θ, θ)`, `−A'ᵀq` at `(θ, t)` and
/// `A'ᵀq` at `(θ, p)`. Between factors (`φ₀ = θ_z`, p = tⱼ) and point sightings (`φ₀ = 0`) share it.
pub(crate) fn frame_curvature(phi: f64, d: [f64; 2], q: [f64; 2]) -> Curvature {
    let (s, c) = phi.sin_cos();
    let ad = [c * d[0] + s * d[1], -s * d[0] + c * d[1]];
    // A' = [[−s, c], [−c, −s]], so A'ᵀq:
    let atq = [-s * q[0] - c * q[1], c * q[0] - s * q[1]];
    let mut blocks = [[[0.0; 3]; 3]; MAX_PAIRS];
    let pose = &mut blocks[Curvature::pair(0, 0, 2)];
    pose[2][2] = -(q[0] * ad[0] + q[1] * ad[1]);
    for k in 0..2 {
        pose[2][k] = -atq[k];
        pose[k][2] = -atq[k];
    }
    let cross = &mut blocks[Curvature::pair(0, 1, 2)];
    cross[2][..2].copy_from_slice(&atq);
    Curvature { blocks }
}

/// The Hessian in `δ = m − t` of a sighting's range `‖δ‖` and bearing `atan2(δy, δx)`, weighted by `qr`
/// and `qb`: with `q = δᵀδ`, `r = √q`,
///
/// ```text
/// ∇²r = (I − δδᵀ/q) / r       ∇²b = [[2δxδy, δy² − δx²], [δy² − δx², −2δxδy]] / q²
/// ```
pub(crate) fn sight_hessian(d: [f64; 2], qr: f64, qb: f64) -> [[f64; 2]; 2] {
    let q = (d[0] * d[0] + d[1] * d[1]).max(1e-300);
    let r = q.sqrt();
    let (xx, xy, yy) = (d[0] * d[0], d[0] * d[1], d[1] * d[1]);
    let (a, b) = (qr / (r * q), qb / (q * q));
    [
        [a * yy + b * 2.0 * xy, -a * xy + b * (yy - xx)],
        [-a * xy + b * (yy - xx), a * xx - b * 2.0 * xy],
    ]
}

/// The curvature of a residual that depends on a pose `(t, θ)` (variable 0) and a landmark `m`
/// (variable 1) through `δ = m − t` alone, with Hessian `h` in `δ` ([`sight_hessian`]): `h` at `(t, t)` and
/// `(m, m)`, `−h` at `(t, m)`.
pub(crate) fn sight_curvature(h: [[f64; 2]; 2], nvars: usize) -> Curvature {
    let mut blocks = [[[0.0; 3]; 3]; MAX_PAIRS];
    for (pair, sign) in [((0, 0), 1.0), ((0, 1), -1.0), ((1, 1), 1.0)] {
        let block = &mut blocks[Curvature::pair(pair.0, pair.1, nvars)];
        for i in 0..2 {
            for j in 0..2 {
                block[i][j] = sign * h[i][j];
            }
        }
    }
    Curvature { blocks }
}

/// Declares every factor kind: `Variant => module::Type`. Generates the modules, [`FactorKind`] (with its
/// [`FactorKind::ALL`] list and names), the [`Factor`] enum and its dispatch. Adding a kind is one line here and
/// one file implementing [`Model`].
macro_rules! factor_kinds {
    ($($kind:ident => $module:ident :: $ty:ident,)+) => {
        $(pub mod $module; pub use $module::$ty;)+

        /// The measurement kinds graphslam models. Names are those used on the command line (`--robust KIND:…`).
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum FactorKind { $(#[doc = concat!("The kind of [`", stringify!($ty), "`].")] $kind,)+ }

        impl FactorKind {
            /// Every kind, in declaration order (the order of [`Factor`]'s variants).
            pub const ALL: [FactorKind; <[&str]>::len(&[$(stringify!($kind)),+])] = [$(FactorKind::$kind,)+];
            /// The kind's name ([`Model::NAME`]): used on the command line and in reports.
            pub fn name(&self) -> &'static str {
                match self { $(FactorKind::$kind => <$ty as Model>::NAME,)+ }
            }
            /// The g2o lines this kind is read from and written as.
            pub fn g2o_layouts(&self) -> &'static [G2oLayout] {
                match self { $(FactorKind::$kind => <$ty as Model>::G2O,)+ }
            }
            /// A factor from one g2o line (see [`Model::from_g2o`]).
            pub fn from_g2o(
                &self,
                layout: usize,
                vars: &[usize],
                nums: &[f64],
                information: Information,
            ) -> Result<Factor, (&'static str, String)> {
                match self {
                    $(FactorKind::$kind => <$ty as Model>::from_g2o(layout, vars, nums, information).map(Factor::$kind),)+
                }
            }
        }

        /// A measurement in the graph.
        #[derive(Debug, Clone, PartialEq)]
        pub enum Factor { $(#[doc = concat!("A [`", stringify!($ty), "`].")] $kind($ty),)+ }

        impl Factor {
            /// Which kind of measurement this is.
            pub fn kind(&self) -> FactorKind {
                match self { $(Factor::$kind(_) => FactorKind::$kind,)+ }
            }
            /// The variables this factor touches (one to [`MAX_VARS`]), in the order of its Jacobians.
            #[inline]
            pub fn vars(&self) -> VarList {
                match self { $(Factor::$kind(f) => f.vars(),)+ }
            }
            /// Replace the variable indices, given in [`Factor::vars`] order (the kinds stay).
            pub fn set_vars(&mut self, vars: &[usize]) {
                match self { $(Factor::$kind(f) => f.set_vars(vars),)+ }
            }
            /// The information matrix `Ω` of the residual (before any robust reweighting).
            pub fn information(&self) -> &Information {
                match self { $(Factor::$kind(f) => &f.information,)+ }
            }
            /// The information matrix, to rescale it (noise overrides, reweighting).
            pub fn information_mut(&mut self) -> &mut Information {
                match self { $(Factor::$kind(f) => &mut f.information,)+ }
            }
            /// Residual and Jacobians at `values`.
            #[inline]
            pub fn linearize(&self, values: &Values) -> Linearized {
                match self { $(Factor::$kind(f) => f.linearize(values),)+ }
            }
            /// Newton's term `Σ_k q_k ∇²e_k` ([`Model::curvature`]); `None` where the model leaves it out.
            #[inline]
            pub fn curvature(&self, values: &Values, q: &[f64; 3]) -> Option<Curvature> {
                match self { $(Factor::$kind(f) => f.curvature(values, q),)+ }
            }
            /// Residual only (cheaper than [`Factor::linearize`] where a model has a cheaper path).
            #[inline]
            pub fn residual(&self, values: &Values) -> [f64; 3] {
                match self { $(Factor::$kind(f) => f.residual(values),)+ }
            }
            /// The g2o layout (an index into [`FactorKind::g2o_layouts`]) and measurement numbers to write.
            pub fn to_g2o(&self, nums: &mut Vec<f64>) -> usize {
                match self { $(Factor::$kind(f) => f.to_g2o(nums),)+ }
            }
            /// What this factor tells the initialiser about poses.
            pub fn pose_hint(&self) -> PoseHint {
                match self { $(Factor::$kind(f) => f.pose_hint(),)+ }
            }
            /// The other end of a relative pose factor and its pose predicted from pose `from` at `x`.
            pub fn propagate(&self, from: usize, x: &crate::geometry::Pose2) -> Option<(usize, crate::geometry::Pose2)> {
                match self { $(Factor::$kind(f) => f.propagate(from, x),)+ }
            }
            /// What this factor tells the initialiser about a landmark, at the poses and biases of `values`.
            pub fn landmark_hint(&self, values: &Values) -> Option<(usize, LandmarkHint)> {
                match self { $(Factor::$kind(f) => f.landmark_hint(values),)+ }
            }
        }
    };
}

factor_kinds! {
    Between => between::BetweenFactor,
    Point => point::PointFactor,
    PosePrior => pose_prior::PosePriorFactor,
    LandmarkPrior => landmark_prior::LandmarkPriorFactor,
    Odometry => odometry::OdometryFactor,
    RangeBearing => range_bearing::RangeBearingFactor,
    Gps => gps::GpsFactor,
    Compass => compass::CompassFactor,
    Gyro => gyro::GyroFactor,
    Range => range::RangeFactor,
    Bearing => bearing::BearingFactor,
}

impl FactorKind {
    /// The kind with this [`FactorKind::name`]; `None` for an unknown name.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
}

impl Factor {
    /// A relative-pose factor between poses that are not consecutive in the file's order: a loop closure
    /// (what `--robust loops` selects and `graphslam corrupt` counts).
    pub fn is_loop_closure(&self) -> bool {
        match self {
            Factor::Between(b) => b.i.abs_diff(b.j) != 1,
            Factor::Odometry(o) => o.i.abs_diff(o.j) != 1,
            _ => false,
        }
    }
    /// A measurement of a landmark from a pose: point, range-bearing, range or bearing.
    pub fn is_sighting(&self) -> bool {
        matches!(
            self.kind(),
            FactorKind::Point | FactorKind::RangeBearing | FactorKind::Range | FactorKind::Bearing
        )
    }
    /// Unweighted χ² contribution `eᵀΩe`.
    #[inline]
    pub fn chi2(&self, values: &Values) -> f64 {
        self.information().mahalanobis2(&self.residual(values))
    }
}

/// Check [`Factor::curvature`] against central differences of `Jᵀq` (q held), the derivative of the
/// Jacobian's rows weighted by `q`: `∂(Σ_k q_k ∂e_k/∂x_a)/∂x_b = Σ_k q_k ∂²e_k/∂x_a∂x_b`.
#[cfg(test)]
pub(crate) fn check_curvature(f: &Factor, values: &Values, q: &[f64; 3]) {
    let lin = f.linearize(values);
    let c = f
        .curvature(values, q)
        .expect("the model gives its curvature");
    let jtq = |vals: &Values, v: usize| -> [f64; 3] {
        let l = f.linearize(vals);
        std::array::from_fn(|a| (0..l.dim).map(|k| q[k] * l.jac[v][k][a]).sum())
    };
    let h = 1e-6;
    for v in 0..lin.nvars {
        for u in 0..lin.nvars {
            for b in 0..lin.vars[u].dim() {
                let mut plus = values.clone();
                let mut minus = values.clone();
                let mut d = [0.0; 3];
                d[b] = h;
                plus.apply(lin.vars[u], &d);
                d[b] = -h;
                minus.apply(lin.vars[u], &d);
                let (gp, gm) = (jtq(&plus, v), jtq(&minus, v));
                for a in 0..lin.vars[v].dim() {
                    let num = (gp[a] - gm[a]) / (2.0 * h);
                    let ana = if v <= u {
                        c.blocks[Curvature::pair(v, u, lin.nvars)][a][b]
                    } else {
                        c.blocks[Curvature::pair(u, v, lin.nvars)][b][a]
                    };
                    assert!(
                        (num - ana).abs() <= 1e-5 * (1.0 + ana.abs()),
                        "{:?}: Σ q ∂²e / ∂{:?}[{a}] ∂{:?}[{b}]: analytic {ana}, numeric {num}",
                        f.kind(),
                        lin.vars[v],
                        lin.vars[u]
                    );
                }
            }
        }
    }
}

/// Central-difference check of a factor's analytic Jacobians, shared by every factor's tests.
#[cfg(test)]
pub(crate) fn check_jacobians(f: &Factor, values: &Values) {
    let lin = f.linearize(values);
    let h = 1e-6;
    for v in 0..lin.nvars {
        let var = lin.vars[v];
        for c in 0..var.dim() {
            let mut plus = values.clone();
            let mut minus = values.clone();
            let mut d = [0.0; 3];
            d[c] = h;
            plus.apply(var, &d);
            d[c] = -h;
            minus.apply(var, &d);
            let ep = f.residual(&plus);
            let em = f.residual(&minus);
            for r in 0..lin.dim {
                let diff = crate::geometry::normalize_angle(ep[r] - em[r]);
                // Angles wrap: a difference near 2π is a wrap, not a derivative.
                let num = if diff.abs() < 1.0 {
                    diff
                } else {
                    ep[r] - em[r]
                } / (2.0 * h);
                let ana = lin.jac[v][r][c];
                assert!(
                    (num - ana).abs() <= 1e-6 * (1.0 + ana.abs()),
                    "{:?}: d e[{r}] / d {var:?}[{c}]: analytic {ana}, numeric {num}",
                    f.kind()
                );
            }
        }
    }
    let e = f.residual(values);
    for r in 0..lin.dim {
        assert_eq!(e[r], lin.e[r], "residual() and linearize() disagree");
    }
}
