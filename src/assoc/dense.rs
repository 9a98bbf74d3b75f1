//! Small dense linear algebra for the association tests: 2×2 and 3×3 blocks, and the symmetric positive
//! definite systems of JCBB's joint innovation (at most a few dozen rows).

/// A 2×2 matrix, row-major.
pub type M2 = [[f64; 2]; 2];
/// A 3×3 matrix, row-major.
pub type M3 = [[f64; 3]; 3];

/// `A Σ Aᵀ` for a 2×3 `A` and a 3×3 `Σ`.
pub fn sandwich23(a: &[[f64; 3]; 3], s: &M3) -> M2 {
    let mut out = [[0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            let mut v = 0.0;
            for k in 0..3 {
                for l in 0..3 {
                    v += a[i][k] * s[k][l] * a[j][l];
                }
            }
            out[i][j] = v;
        }
    }
    out
}

/// `A Σ Aᵀ` for 2×2 `A` (the top-left of a 3×3 Jacobian block) and `Σ`.
pub fn sandwich22(a: &[[f64; 3]; 3], s: &M2) -> M2 {
    let mut out = [[0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            let mut v = 0.0;
            for k in 0..2 {
                for l in 0..2 {
                    v += a[i][k] * s[k][l] * a[j][l];
                }
            }
            out[i][j] = v;
        }
    }
    out
}

/// The element-wise sum `A + B`.
pub fn add2(a: &M2, b: &M2) -> M2 {
    [
        [a[0][0] + b[0][0], a[0][1] + b[0][1]],
        [a[1][0] + b[1][0], a[1][1] + b[1][1]],
    ]
}

/// The inverse of a 2×2 matrix, `None` when it is singular or not finite.
pub fn inv2(m: &M2) -> Option<M2> {
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    if !(det.is_finite() && det > 0.0) {
        return None;
    }
    Some([
        [m[1][1] / det, -m[0][1] / det],
        [-m[1][0] / det, m[0][0] / det],
    ])
}

/// `eᵀ S⁻¹ e` for a 2×2 positive definite `S`; infinity when `S` is singular.
pub fn mahalanobis2(e: [f64; 2], s: &M2) -> f64 {
    match inv2(s) {
        Some(i) => {
            e[0] * (i[0][0] * e[0] + i[0][1] * e[1]) + e[1] * (i[1][0] * e[0] + i[1][1] * e[1])
        }
        None => f64::INFINITY,
    }
}

/// The 3×3 inverse, `None` when singular or not finite.
pub fn inv3(m: &M3) -> Option<M3> {
    let out = crate::factors::noise::invert_small(3, m);
    out.iter().flatten().all(|v| v.is_finite()).then_some(out)
}

/// The top-left 2×2 block of a 3×3 matrix (a Jacobian block's landmark or position part).
pub fn m2_of(m: &[[f64; 3]; 3]) -> M2 {
    [[m[0][0], m[0][1]], [m[1][0], m[1][1]]]
}

/// A row-major dense symmetric matrix of order `n`.
#[derive(Debug, Clone)]
pub struct Sym {
    /// The order (rows = columns).
    pub n: usize,
    /// The `n²` entries, row-major: entry `(i, j)` at `a[i * n + j]`.
    pub a: Vec<f64>,
}

impl Sym {
    /// The `n × n` zero matrix.
    pub fn zeros(n: usize) -> Self {
        Self {
            n,
            a: vec![0.0; n * n],
        }
    }
    /// The entry `(i, j)`, to write; panics when `i` or `j` is not below `n`.
    pub fn at(&mut self, i: usize, j: usize) -> &mut f64 {
        &mut self.a[i * self.n + j]
    }
    /// `vᵀ A⁻¹ v` by Cholesky; infinity when `A` is not positive definite.
    pub fn mahalanobis2(&self, v: &[f64]) -> f64 {
        let n = self.n;
        let mut l = self.a.clone();
        for j in 0..n {
            let mut d = l[j * n + j];
            for k in 0..j {
                d -= l[j * n + k] * l[j * n + k];
            }
            if !(d > 0.0 && d.is_finite()) {
                return f64::INFINITY;
            }
            let d = d.sqrt();
            l[j * n + j] = d;
            for i in j + 1..n {
                let mut s = l[i * n + j];
                for k in 0..j {
                    s -= l[i * n + k] * l[j * n + k];
                }
                l[i * n + j] = s / d;
            }
        }
        // Forward substitution L y = v; the result is |y|².
        let mut y = v.to_vec();
        let mut out = 0.0;
        for i in 0..n {
            let mut s = y[i];
            for k in 0..i {
                s -= l[i * n + k] * y[k];
            }
            y[i] = s / l[i * n + i];
            out += y[i] * y[i];
        }
        out
    }
}

/// The χ² quantile with `k` degrees of freedom at probability `p` (Wilson & Hilferty 1931:
/// `k (1 − 2/(9k) + z √(2/(9k)))³`, `z` the normal quantile; within 0.5 % of the exact value for k ≥ 2 at
/// p = 0.99, e.g. 9.22 for 9.21 at k = 2).
pub fn chi2_quantile(k: usize, p: f64) -> f64 {
    let k = k.max(1) as f64;
    let z = normal_quantile(p);
    let c = 2.0 / (9.0 * k);
    k * (1.0 - c + z * c.sqrt()).powi(3)
}

/// The standard normal quantile (Acklam's rational approximation, relative error < 1.2e-9).
pub fn normal_quantile(p: f64) -> f64 {
    let p = p.clamp(1e-300, 1.0 - 1e-16);
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chi2_quantiles_match_tables() {
        // Tables: χ²₂(0.99) = 9.210, χ²₄(0.99) = 13.277, χ²₁₀(0.99) = 23.209, χ²₂(0.95) = 5.991.
        for (k, p, want) in [
            (2, 0.99, 9.210),
            (4, 0.99, 13.277),
            (10, 0.99, 23.209),
            (2, 0.95, 5.991),
        ] {
            let got = chi2_quantile(k, p);
            assert!((got - want).abs() / want < 0.01, "k {k} p {p}: {got}");
        }
    }

    #[test]
    fn dense_mahalanobis_matches_2x2() {
        let s = [[2.0, 0.3], [0.3, 1.0]];
        let mut d = Sym::zeros(2);
        for i in 0..2 {
            for j in 0..2 {
                *d.at(i, j) = s[i][j];
            }
        }
        let e = [0.7, -1.1];
        assert!((d.mahalanobis2(&e) - mahalanobis2(e, &s)).abs() < 1e-12);
    }
}
