//! Noise models: information matrices (inverse covariances) and robust kernels.
//!
//! A factor with residual `e` and information `Ω` contributes `s = eᵀ Ω e` to χ² (g2o's convention). A robust
//! kernel replaces `s` by `ρ(s)`; iteratively reweighted least squares linearizes it by scaling `Ω` with the
//! weight `ρ'(s)` (g2o's first-order robustification), so the solvers never see the kernel.

use std::fmt;

/// Why an information or covariance matrix was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoiseError {
    /// An entry is NaN or infinite.
    #[error("information matrix has a non-finite entry")]
    NotFinite,
    /// The leading principal minor of this order (1-based) is not positive: the matrix is not positive definite.
    #[error(
        "information matrix is not symmetric positive definite (leading minor {0} is not positive)"
    )]
    NotPositiveDefinite(usize),
    /// A standard deviation that is zero, negative or not finite.
    #[error("standard deviation must be positive and finite, got {0}")]
    BadSigma(f64),
}

/// A symmetric positive-definite information matrix of dimension 1, 2 or 3, stored as the upper triangle of
/// a 3×3 matrix (6 numbers: every factor holds one, so 24 bytes less per factor than the full 3×3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Information {
    /// Dimension of the residual, 1 to 3; entries outside the top-left `dim × dim` block are zero.
    pub dim: usize,
    /// The upper triangle row by row: `(0,0) (0,1) (0,2) (1,1) (1,2) (2,2)`.
    upper: [f64; 6],
}

/// Index in [`Information`]'s upper triangle of entry `(r, c)`, either order.
const UPPER: [[usize; 3]; 3] = [[0, 1, 2], [1, 3, 4], [2, 4, 5]];

impl Information {
    /// From a full symmetric matrix (only the upper triangle is read). Checked for finiteness and definiteness.
    pub fn new(dim: usize, m: [[f64; 3]; 3]) -> Result<Self, NoiseError> {
        assert!(
            (1..=3).contains(&dim),
            "information dimension must be 1..=3"
        );
        let mut upper = [0.0; 6];
        for r in 0..dim {
            for c in r..dim {
                if !m[r][c].is_finite() {
                    return Err(NoiseError::NotFinite);
                }
                upper[UPPER[r][c]] = m[r][c];
            }
        }
        let info = Self { dim, upper };
        info.check_positive_definite()?;
        Ok(info)
    }
    /// 3×3 from g2o's upper-triangle order `I11 I12 I13 I22 I23 I33`.
    pub fn from_upper3(v: [f64; 6]) -> Result<Self, NoiseError> {
        Self::new(
            3,
            [[v[0], v[1], v[2]], [v[1], v[3], v[4]], [v[2], v[4], v[5]]],
        )
    }
    /// 2×2 from `I11 I12 I22`.
    pub fn from_upper2(v: [f64; 3]) -> Result<Self, NoiseError> {
        Self::new(2, [[v[0], v[1], 0.0], [v[1], v[2], 0.0], [0.0; 3]])
    }
    /// `dim`×`dim` from its upper triangle row by row (`v` has `dim(dim+1)/2` entries).
    pub fn from_upper(dim: usize, v: &[f64]) -> Result<Self, NoiseError> {
        match dim {
            1 => Self::new(1, [[v[0], 0.0, 0.0], [0.0; 3], [0.0; 3]]),
            2 => Self::from_upper2([v[0], v[1], v[2]]),
            _ => Self::from_upper3([v[0], v[1], v[2], v[3], v[4], v[5]]),
        }
    }
    /// 1×1 information `1/σ²`.
    pub fn scalar(sigma: f64) -> Result<Self, NoiseError> {
        Self::from_sigmas(&[sigma])
    }
    /// Diagonal 3×3 information from standard deviations known at compile time (a reader's defaults). A
    /// σ that is not positive and finite fails the build when used in a `const`.
    pub const fn from_sigmas3_const(s: [f64; 3]) -> Self {
        assert!(
            s[0] > 0.0
                && s[1] > 0.0
                && s[2] > 0.0
                && s[0].is_finite()
                && s[1].is_finite()
                && s[2].is_finite()
        );
        Self {
            dim: 3,
            upper: [
                1.0 / (s[0] * s[0]),
                0.0,
                0.0,
                1.0 / (s[1] * s[1]),
                0.0,
                1.0 / (s[2] * s[2]),
            ],
        }
    }
    /// Diagonal information from standard deviations.
    pub fn from_sigmas(sigmas: &[f64]) -> Result<Self, NoiseError> {
        let mut m = [[0.0; 3]; 3];
        for (i, &s) in sigmas.iter().enumerate() {
            if !(s.is_finite() && s > 0.0) {
                return Err(NoiseError::BadSigma(s));
            }
            m[i][i] = 1.0 / (s * s);
        }
        Self::new(sigmas.len(), m)
    }
    /// The inverse of a symmetric positive-definite covariance matrix.
    pub fn from_covariance(dim: usize, cov: [[f64; 3]; 3]) -> Result<Self, NoiseError> {
        let c = Self::new(dim, cov)?; // validates
        Self::new(dim, c.inverse())
    }
    /// The matrix as a full symmetric 3×3 (zero outside the top-left `dim × dim` block).
    #[inline]
    pub fn m(&self) -> [[f64; 3]; 3] {
        let u = &self.upper;
        [[u[0], u[1], u[2]], [u[1], u[3], u[4]], [u[2], u[4], u[5]]]
    }
    /// Entry `(r, c)`.
    #[inline]
    pub fn get(&self, r: usize, c: usize) -> f64 {
        self.upper[UPPER[r][c]]
    }
    /// Divide diagonal entry `(c, c)` (`Some(c)`), or every entry (`None`), by `by`: a noise scale.
    pub fn divide(&mut self, component: Option<usize>, by: f64) {
        match component {
            Some(c) => self.upper[UPPER[c][c]] /= by,
            None => self.upper.iter_mut().for_each(|v| *v /= by),
        }
    }
    /// Upper-triangle entries in g2o's order (row by row).
    pub fn upper(&self) -> Vec<f64> {
        let mut v = Vec::with_capacity(6);
        for r in 0..self.dim {
            for c in r..self.dim {
                v.push(self.get(r, c));
            }
        }
        v
    }
    /// `eᵀ Ω e`.
    #[inline]
    pub fn mahalanobis2(&self, e: &[f64; 3]) -> f64 {
        let m = self.m();
        let mut s = 0.0;
        for r in 0..self.dim {
            let mut t = 0.0;
            for c in 0..self.dim {
                t += m[r][c] * e[c];
            }
            s += e[r] * t;
        }
        s
    }
    fn cholesky(&self) -> Result<[[f64; 3]; 3], NoiseError> {
        let n = self.dim;
        let m = self.m();
        let mut l = [[0.0; 3]; 3];
        for j in 0..n {
            let mut d = m[j][j];
            for k in 0..j {
                d -= l[j][k] * l[j][k];
            }
            if d.is_nan() || d <= 0.0 {
                return Err(NoiseError::NotPositiveDefinite(j + 1));
            }
            l[j][j] = d.sqrt();
            for i in j + 1..n {
                let mut s = m[i][j];
                for k in 0..j {
                    s -= l[i][k] * l[j][k];
                }
                l[i][j] = s / l[j][j];
            }
        }
        Ok(l)
    }
    fn check_positive_definite(&self) -> Result<(), NoiseError> {
        self.cholesky().map(|_| ())
    }
    /// The inverse (a covariance), by Gauss-Jordan on the small block.
    pub fn inverse(&self) -> [[f64; 3]; 3] {
        invert_small(self.dim, &self.m())
    }
}

/// Invert a small (n ≤ 3) non-singular matrix. Returns non-finite entries if it is singular.
pub fn invert_small(n: usize, m: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut out = [[0.0; 3]; 3];
    match n {
        1 => out[0][0] = 1.0 / m[0][0],
        2 => {
            let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
            out[0][0] = m[1][1] / det;
            out[0][1] = -m[0][1] / det;
            out[1][0] = -m[1][0] / det;
            out[1][1] = m[0][0] / det;
        }
        _ => {
            let a = m;
            let c00 = a[1][1] * a[2][2] - a[1][2] * a[2][1];
            let c01 = a[1][2] * a[2][0] - a[1][0] * a[2][2];
            let c02 = a[1][0] * a[2][1] - a[1][1] * a[2][0];
            let det = a[0][0] * c00 + a[0][1] * c01 + a[0][2] * c02;
            out[0][0] = c00 / det;
            out[1][0] = c01 / det;
            out[2][0] = c02 / det;
            out[0][1] = (a[0][2] * a[2][1] - a[0][1] * a[2][2]) / det;
            out[1][1] = (a[0][0] * a[2][2] - a[0][2] * a[2][0]) / det;
            out[2][1] = (a[0][1] * a[2][0] - a[0][0] * a[2][1]) / det;
            out[0][2] = (a[0][1] * a[1][2] - a[0][2] * a[1][1]) / det;
            out[1][2] = (a[0][2] * a[1][0] - a[0][0] * a[1][2]) / det;
            out[2][2] = (a[0][0] * a[1][1] - a[0][1] * a[1][0]) / det;
        }
    }
    out
}

/// A robust kernel `ρ(s)` applied to the squared Mahalanobis error `s = eᵀΩe`, with g2o's parameterisation
/// (the parameter is a threshold on the *unsquared* error √s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RobustKernel {
    /// Plain least squares: `ρ(s) = s`.
    None,
    /// `ρ(s) = s` for `s ≤ δ²`, else `2δ√s − δ²`.
    Huber(f64),
    /// `ρ(s) = c² ln(1 + s/c²)`.
    Cauchy(f64),
    /// `ρ(s) = c²/3 (1 − (1 − s/c²)³)` for `s ≤ c²`, else `c²/3`: outliers get zero weight.
    Tukey(f64),
    /// Geman-McClure: `ρ(s) = c² s / (c² + s)`, weight `c⁴ / (c² + s)²`. Bounded (→ c²) and smooth, it
    /// keeps a small weight on every outlier. It is also what switchable constraints with a linear switch
    /// and a switch prior of information `c²` reduce to once each switch is at its optimum (Sünderhauf &
    /// Protzel 2012; Agarwal et al. 2013).
    GemanMcClure(f64),
    /// Dynamic covariance scaling (Agarwal et al., ICRA 2013) with `Φ` in units of `s` (not √s): each
    /// factor's information is scaled by `w = min(1, 2Φ/(Φ + s))²`. `ρ` is the cost whose derivative is that
    /// weight: `s` for `s ≤ Φ`, else `3Φ − 4Φ²/(Φ + s)`, so accepting a step by its cost and weighting by
    /// `ρ'` agree (g2o reports `w·s` instead, which is not the integral of its weight).
    Dcs(f64),
    /// Switchable constraints (Sünderhauf & Protzel 2012) with switch-prior information `Φ`: the solver
    /// estimates a switch per factor (`solve::robust`). Where no switch is at hand, `ρ` is the term with
    /// the switch at its optimum, which is Geman-McClure with `c² = Φ`.
    Switchable(f64),
}

impl RobustKernel {
    /// `(ρ(s), ρ'(s))`.
    #[inline]
    pub fn rho(&self, s: f64) -> (f64, f64) {
        match *self {
            RobustKernel::None => (s, 1.0),
            RobustKernel::Huber(d) => {
                let d2 = d * d;
                if s <= d2 {
                    (s, 1.0)
                } else {
                    let r = s.sqrt();
                    (2.0 * d * r - d2, d / r)
                }
            }
            RobustKernel::Cauchy(c) => {
                let c2 = c * c;
                let a = 1.0 + s / c2;
                (c2 * a.ln(), 1.0 / a)
            }
            RobustKernel::Tukey(c) => {
                let c2 = c * c;
                if s <= c2 {
                    let a = 1.0 - s / c2;
                    (c2 / 3.0 * (1.0 - a * a * a), a * a)
                } else {
                    (c2 / 3.0, 0.0)
                }
            }
            RobustKernel::GemanMcClure(c) => {
                let c2 = c * c;
                let a = c2 + s;
                (c2 * s / a, c2 * c2 / (a * a))
            }
            RobustKernel::Dcs(phi) => {
                if s <= phi {
                    (s, 1.0)
                } else {
                    let a = phi + s;
                    (3.0 * phi - 4.0 * phi * phi / a, 4.0 * phi * phi / (a * a))
                }
            }
            RobustKernel::Switchable(phi) => {
                let a = phi + s;
                (phi * s / a, phi * phi / (a * a))
            }
        }
    }
    /// Parse `huber:1.345`, `cauchy:1`, `tukey:4.685`, `gm:1`, `dcs:1`, `switchable:1`, `none`.
    pub fn parse(s: &str) -> Result<Self, String> {
        let mut it = s.splitn(2, ':');
        let name = it.next().unwrap_or("").trim().to_ascii_lowercase();
        let param = it.next();
        let value = |default: f64| -> Result<f64, String> {
            match param {
                None => Ok(default),
                Some(p) => match p.trim().parse::<f64>() {
                    Ok(v) if KERNEL_PARAMETER_RANGE.contains(&v) => Ok(v),
                    _ => Err(format!(
                        "kernel parameter must be a number in [{:e}, {:e}], got '{p}'",
                        KERNEL_PARAMETER_RANGE.start(),
                        KERNEL_PARAMETER_RANGE.end()
                    )),
                },
            }
        };
        match name.as_str() {
            "none" | "l2" => Ok(RobustKernel::None),
            "huber" => Ok(RobustKernel::Huber(value(1.345)?)),
            "cauchy" => Ok(RobustKernel::Cauchy(value(1.0)?)),
            "tukey" => Ok(RobustKernel::Tukey(value(4.685)?)),
            "gm" | "geman-mcclure" => Ok(RobustKernel::GemanMcClure(value(1.0)?)),
            "dcs" => Ok(RobustKernel::Dcs(value(1.0)?)),
            "switchable" | "sc" => Ok(RobustKernel::Switchable(value(1.0)?)),
            _ => Err(format!(
                "unknown robust kernel '{name}' (expected none, huber, cauchy, tukey, gm, dcs, \
                 switchable or gnc)"
            )),
        }
    }
}

/// The kernel thresholds accepted (in units of the whitened residual): below 1e-6 every residual would be an
/// outlier, above 1e6 none; both ends keep ρ and its weight normal floating-point numbers.
pub const KERNEL_PARAMETER_RANGE: std::ops::RangeInclusive<f64> = 1e-6..=1e6;

impl fmt::Display for RobustKernel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RobustKernel::None => write!(f, "none"),
            RobustKernel::Huber(d) => write!(f, "huber:{d}"),
            RobustKernel::Cauchy(c) => write!(f, "cauchy:{c}"),
            RobustKernel::Tukey(c) => write!(f, "tukey:{c}"),
            RobustKernel::GemanMcClure(c) => write!(f, "gm:{c}"),
            RobustKernel::Dcs(phi) => write!(f, "dcs:{phi}"),
            RobustKernel::Switchable(phi) => write!(f, "switchable:{phi}"),
        }
    }
}

/// The noise GraphSLAM assumes for a lab world (standard deviations): `R` of the odometry factors and `Q` of the
/// range-bearing sightings. Files of the lab's format carry it in their `GRAPHSLAM_LAB_NOISE` line
/// (`io::ReadReport::lab_noise`); `lab::NoiseOverride` puts new values on a problem.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabNoise {
    /// Motion noise σx, σy, σθ of `R`.
    pub motion: [f64; 3],
    /// Measurement noise σ_range, σ_bearing of `Q`.
    pub measurement: [f64; 2],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernel_parameters_outside_their_range_are_refused() {
        assert_eq!(
            RobustKernel::parse("cauchy:1"),
            Ok(RobustKernel::Cauchy(1.0))
        );
        assert_eq!(RobustKernel::parse("huber"), Ok(RobustKernel::Huber(1.345)));
        for bad in [
            "tukey:1e-320",
            "huber:1e7",
            "cauchy:0",
            "huber:-1",
            "tukey:nan",
            "huber:inf",
            "huber:x",
        ] {
            let e = RobustKernel::parse(bad).unwrap_err();
            assert!(e.contains("[1e-6, 1e6]"), "{bad}: {e}");
        }
    }

    #[test]
    fn rejects_indefinite_and_nan() {
        assert!(Information::from_upper3([1.0, 0.0, 0.0, 1.0, 0.0, -1.0]).is_err());
        assert!(Information::from_upper3([1.0, 2.0, 0.0, 1.0, 0.0, 1.0]).is_err());
        assert!(Information::from_upper2([f64::NAN, 0.0, 1.0]).is_err());
        assert!(Information::from_upper3([2.0, 0.1, 0.0, 3.0, 0.2, 4.0]).is_ok());
    }

    #[test]
    fn covariance_inverse_roundtrip() {
        let c = [[2.0, 0.3, 0.1], [0.3, 1.0, 0.2], [0.1, 0.2, 0.5]];
        let i = Information::from_covariance(3, c).unwrap();
        for r in 0..3 {
            for k in 0..3 {
                let p: f64 = (0..3).map(|j| c[r][j] * i.get(j, k)).sum();
                assert!((p - if r == k { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn kernel_derivatives_match_finite_differences() {
        for k in [
            RobustKernel::Huber(1.3),
            RobustKernel::Cauchy(0.7),
            RobustKernel::Tukey(2.0),
            RobustKernel::GemanMcClure(1.5),
            RobustKernel::Dcs(2.0),
            RobustKernel::Switchable(0.5),
        ] {
            for s in [0.1, 1.0, 3.0, 10.0] {
                let h = 1e-6;
                let d = (k.rho(s + h).0 - k.rho(s - h).0) / (2.0 * h);
                assert!(
                    (d - k.rho(s).1).abs() < 1e-6,
                    "{k} at {s}: {d} vs {}",
                    k.rho(s).1
                );
            }
        }
        assert_eq!(
            RobustKernel::parse("huber:2").unwrap(),
            RobustKernel::Huber(2.0)
        );
        assert!(RobustKernel::parse("bogus:1").is_err());
        assert!(RobustKernel::parse("huber:-1").is_err());
    }
}
