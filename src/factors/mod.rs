//! Measurement models: one file each, with the math in its doc comment.
//!
//! Every factor turns the current estimate into a residual `e` (measurement prediction minus measurement, angles
//! normalised) and its Jacobians with respect to the variables it touches. The solvers see only [`Linearized`]:
//! `e`, the Jacobian blocks, and the information matrix `Ω`. Factors live in the [`Factor`] enum so the
//! linearization loop is monomorphic (no `Box<dyn>` per factor).
//!
//! State increments are additive on `(x, y, θ)` and on landmark `(x, y)` (g2o's `VertexSE2`/`VertexPointXY`
//! parameterisation), so Jacobians are plain partial derivatives, checked against central differences in each
//! file's tests.

pub mod bearing;
pub mod between;
pub mod compass;
pub mod gps;
pub mod gyro;
pub mod landmark_prior;
pub mod noise;
pub mod odometry;
pub mod point;
pub mod pose_prior;
pub mod range;
pub mod range_bearing;

pub use bearing::BearingFactor;
pub use between::BetweenFactor;
pub use compass::CompassFactor;
pub use gps::GpsFactor;
pub use gyro::GyroFactor;
pub use landmark_prior::LandmarkPriorFactor;
pub use noise::{Information, RobustKernel};
pub use odometry::OdometryFactor;
pub use point::PointFactor;
pub use pose_prior::PosePriorFactor;
pub use range::RangeFactor;
pub use range_bearing::RangeBearingFactor;

use crate::graph::Values;

/// A variable a factor depends on: an index into [`Values::poses`], [`Values::landmarks`] or
/// [`Values::biases`] (a sensor's constant offset, estimated with the map).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Var {
    Pose(usize),
    Landmark(usize),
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
    pub e: [f64; 3],
    pub nvars: usize,
    pub vars: [Var; MAX_VARS],
    /// `jac[v][row][col]` = ∂e_row / ∂(vars[v])_col.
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

/// The measurement kinds graphslam models. Names are those used on the command line (`--robust KIND:…`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FactorKind {
    Between,
    Point,
    PosePrior,
    LandmarkPrior,
    Odometry,
    RangeBearing,
    Gps,
    Compass,
    Gyro,
    Range,
    Bearing,
}

impl FactorKind {
    pub const ALL: [FactorKind; 11] = [
        FactorKind::Between,
        FactorKind::Point,
        FactorKind::PosePrior,
        FactorKind::LandmarkPrior,
        FactorKind::Odometry,
        FactorKind::RangeBearing,
        FactorKind::Gps,
        FactorKind::Compass,
        FactorKind::Gyro,
        FactorKind::Range,
        FactorKind::Bearing,
    ];
    pub fn name(&self) -> &'static str {
        match self {
            FactorKind::Between => "between",
            FactorKind::Point => "point",
            FactorKind::PosePrior => "pose-prior",
            FactorKind::LandmarkPrior => "landmark-prior",
            FactorKind::Odometry => "odometry",
            FactorKind::RangeBearing => "range-bearing",
            FactorKind::Gps => "gps",
            FactorKind::Compass => "compass",
            FactorKind::Gyro => "gyro",
            FactorKind::Range => "range",
            FactorKind::Bearing => "bearing",
        }
    }
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// A measurement in the graph.
#[derive(Debug, Clone, PartialEq)]
pub enum Factor {
    Between(BetweenFactor),
    Point(PointFactor),
    PosePrior(PosePriorFactor),
    LandmarkPrior(LandmarkPriorFactor),
    Odometry(OdometryFactor),
    RangeBearing(RangeBearingFactor),
    Gps(GpsFactor),
    Compass(CompassFactor),
    Gyro(GyroFactor),
    Range(RangeFactor),
    Bearing(BearingFactor),
}

macro_rules! dispatch {
    ($self:ident, $f:ident => $e:expr) => {
        match $self {
            Factor::Between($f) => $e,
            Factor::Point($f) => $e,
            Factor::PosePrior($f) => $e,
            Factor::LandmarkPrior($f) => $e,
            Factor::Odometry($f) => $e,
            Factor::RangeBearing($f) => $e,
            Factor::Gps($f) => $e,
            Factor::Compass($f) => $e,
            Factor::Gyro($f) => $e,
            Factor::Range($f) => $e,
            Factor::Bearing($f) => $e,
        }
    };
}

impl Factor {
    pub fn kind(&self) -> FactorKind {
        match self {
            Factor::Between(_) => FactorKind::Between,
            Factor::Point(_) => FactorKind::Point,
            Factor::PosePrior(_) => FactorKind::PosePrior,
            Factor::LandmarkPrior(_) => FactorKind::LandmarkPrior,
            Factor::Odometry(_) => FactorKind::Odometry,
            Factor::RangeBearing(_) => FactorKind::RangeBearing,
            Factor::Gps(_) => FactorKind::Gps,
            Factor::Compass(_) => FactorKind::Compass,
            Factor::Gyro(_) => FactorKind::Gyro,
            Factor::Range(_) => FactorKind::Range,
            Factor::Bearing(_) => FactorKind::Bearing,
        }
    }
    /// The variables this factor touches (one to three).
    pub fn vars(&self) -> Vec<Var> {
        let (p, l) = (Var::Pose, Var::Landmark);
        match self {
            Factor::Between(f) => vec![p(f.i), p(f.j)],
            Factor::Point(f) => vec![p(f.pose), l(f.landmark)],
            Factor::PosePrior(f) => vec![p(f.pose)],
            Factor::LandmarkPrior(f) => vec![l(f.landmark)],
            Factor::Odometry(f) => vec![p(f.i), p(f.j)],
            Factor::RangeBearing(f) => vec![p(f.pose), l(f.landmark)],
            Factor::Gps(f) => vec![p(f.pose)],
            Factor::Compass(f) => vec![p(f.pose)],
            Factor::Gyro(f) => vec![p(f.i), p(f.j)],
            Factor::Range(f) => f.vars(),
            Factor::Bearing(f) => vec![p(f.pose), l(f.landmark)],
        }
    }
    pub fn information(&self) -> &Information {
        dispatch!(self, f => &f.information)
    }
    pub fn information_mut(&mut self) -> &mut Information {
        dispatch!(self, f => &mut f.information)
    }
    /// Residual and Jacobians at `values`.
    #[inline]
    pub fn linearize(&self, values: &Values) -> Linearized {
        dispatch!(self, f => f.linearize(values))
    }
    /// Residual only (cheaper than [`Factor::linearize`] where a model has a cheaper path).
    #[inline]
    pub fn residual(&self, values: &Values) -> [f64; 3] {
        dispatch!(self, f => f.residual(values))
    }
    /// Unweighted χ² contribution `eᵀΩe`.
    #[inline]
    pub fn chi2(&self, values: &Values) -> f64 {
        self.information().mahalanobis2(&self.residual(values))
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
