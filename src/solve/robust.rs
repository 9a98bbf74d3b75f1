//! Robust estimation: which factors are robust and how, and what each one adds to `Ω` and `ξ`.
//!
//! A rule `SELECTOR:KERNEL[:PARAM]` puts a kernel on the factors it selects (the last matching rule wins). A
//! selector is `all`, a factor kind, `loops` (relative-pose factors between poses that are not consecutive:
//! loop closures) or `sightings` (every landmark measurement). Factors no rule selects are *known inliers*:
//! plain least squares.
//!
//! Three ways of being robust share this module:
//!
//! - **M-estimators** ([`RobustKernel`]): the factor's term is `ρ(s)`, `s = eᵀΩe`, and iteratively
//!   reweighted least squares puts `ρ'(s)·Ω` into the system.
//! - **Switchable constraints** (Sünderhauf & Protzel, IROS 2012): a switch variable `σ ∈ [0, 1]` per factor
//!   scales its residual, with a prior `Φ(1 − σ)²` pulling it to 1: the term is `σ² s + Φ (1 − σ)²`. The
//!   switches are estimated jointly with the map. Each switch touches one factor only, so its 1×1 block is
//!   eliminated from the Gauss-Newton system on the spot (a Schur complement, like Thrun's landmark
//!   reduction) and recovered after the step ([`switch_step`]). With `g = JᵀΩe`:
//!   `H_xx = σ² JᵀΩJ`, `H_xσ = σ g`, `H_σσ = s + Φ`, `b_x = σ² g`, `b_σ = σ s − Φ(1 − σ)`, so the factor adds
//!   `σ² (JᵀΩJ − g gᵀ / (s + Φ))` to `Ω` (positive semi-definite by Cauchy-Schwarz) and `σΦ / (s + Φ) · g` to
//!   `b`, and `δσ = −(b_σ + σ gᵀδx) / (s + Φ)`, clamped to `[0, 1]`.
//! - **Graduated non-convexity** ([`super::gnc`]): a weight `w ∈ [0, 1]` per factor, held fixed during a step
//!   and updated between steps; the term is `w·s`.

use crate::factors::{Factor, FactorKind, RobustKernel};
use crate::graph::{Problem, Values};

/// Which factors a rule applies to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Selector {
    /// Every factor.
    All,
    /// Every factor of one kind.
    Kind(FactorKind),
    /// Relative-pose factors (between, odometry) whose poses are not consecutive: loop closures.
    Loops,
    /// Landmark measurements: point, range-bearing, range, bearing.
    Sightings,
}

impl Selector {
    /// Whether factor `f` is selected.
    pub fn matches(&self, f: &Factor) -> bool {
        match self {
            Selector::All => true,
            Selector::Kind(k) => f.kind() == *k,
            Selector::Loops => f.is_loop_closure(),
            Selector::Sightings => f.is_sighting(),
        }
    }
    /// A selector from its name: `all`, `loops`, `sightings` or a factor kind's name; the error lists them.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "all" => Ok(Selector::All),
            "loops" => Ok(Selector::Loops),
            "sightings" => Ok(Selector::Sightings),
            _ => FactorKind::parse(s).map(Selector::Kind).ok_or_else(|| {
                let names: Vec<_> = FactorKind::ALL.iter().map(|k| k.name()).collect();
                format!(
                    "unknown factor kind '{s}' (expected all, loops, sightings, {})",
                    names.join(", ")
                )
            }),
        }
    }
    /// The selector's name, as [`Selector::parse`] reads it.
    pub fn name(&self) -> &'static str {
        match self {
            Selector::All => "all",
            Selector::Kind(k) => k.name(),
            Selector::Loops => "loops",
            Selector::Sightings => "sightings",
        }
    }
}

/// A factor's final weight below this: it is reported as down-weighted.
pub const DOWNWEIGHTED: f64 = 0.9;
/// Below this: rejected (an outlier).
pub const REJECTED: f64 = 0.1;

/// The factors graduated non-convexity and `--robust auto` treat as possible outliers: loop closures,
/// sightings and absolute signals (GPS, compass). Odometry and controls between consecutive poses, priors and
/// gyro rates are known inliers (they are what holds the path together while the rest is judged).
pub fn outlier_prone(f: &Factor) -> bool {
    f.is_loop_closure()
        || f.is_sighting()
        || matches!(f.kind(), FactorKind::Gps | FactorKind::Compass)
}

/// Which graduated non-convexity loss ([`super::gnc`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GncLoss {
    /// Truncated least squares: inliers weigh 1, outliers 0.
    Tls,
    /// Geman-McClure.
    GemanMcClure,
}

/// Graduated non-convexity's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GncOptions {
    /// Which loss: truncated least squares or Geman-McClure.
    pub loss: GncLoss,
    /// Threshold `c̄` on the whitened error √s; `None`: per residual dimension d, `c̄² = χ²_d(0.999)`.
    pub threshold: Option<f64>,
    /// `c̄²` times this on the loop closures: 1, or what `--robust auto` measured where its closures have a
    /// heavy tail ([`super::gnc::tail_scale`]).
    pub loop_scale: f64,
    /// μ's factor per step (Yang et al.: 1.4).
    pub mu_step: f64,
    /// Start the schedule at the initial estimate's residuals (`false`: at μ = 1, for a start already near
    /// the answer, as `--robust auto` does after its robust phase).
    pub from_convex: bool,
}

impl Default for GncOptions {
    fn default() -> Self {
        Self {
            loss: GncLoss::Tls,
            threshold: None,
            loop_scale: 1.0,
            mu_step: 1.4,
            from_convex: true,
        }
    }
}

/// Robust kernels per selector, and graduated non-convexity.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RobustConfig {
    /// `(selector, kernel)` rules; for each factor the last rule that selects it wins, none: plain least squares.
    pub rules: Vec<(Selector, RobustKernel)>,
    /// Graduated non-convexity over the [`outlier_prone`] factors, on top of any rules.
    pub gnc: Option<GncOptions>,
    /// `--robust auto`: TLS after each of the two warm kernels ([`super::gnc::WARM_KERNELS`]), the lower TLS
    /// objective kept.
    pub auto: bool,
    /// Factors (indices, ascending) held as known inliers whatever their kind: no kernel, no GNC weight
    /// (the sightings [`crate::assoc::reassociate`] restores after its leave-one-out test).
    pub inliers: Vec<usize>,
    /// Factors (indices, ascending) held as known outliers: weight 0 throughout (the loop closures
    /// [`super::audit`] finds holding a wrong basin).
    pub outliers: Vec<usize>,
    /// `--robust auto` audits the accepted loop closures by their leave-one-out residuals
    /// ([`super::audit`]); `--no-audit` turns it off.
    pub no_audit: bool,
    /// `--robust auto` on a landmark graph without loop closures also starts from the joint relaxation
    /// and keeps the answer with the lower TLS objective ([`super::auto`]): set where the start is left
    /// to the solver (`--init auto`).
    pub relaxed_start: bool,
}

impl RobustConfig {
    /// Whether factor `k` is declared a known inlier ([`RobustConfig::inliers`]).
    #[inline]
    pub fn is_known_inlier(&self, k: usize) -> bool {
        !self.inliers.is_empty() && self.inliers.binary_search(&k).is_ok()
    }
    /// Whether factor `k` is declared a known outlier ([`RobustConfig::outliers`]).
    #[inline]
    pub fn is_known_outlier(&self, k: usize) -> bool {
        !self.outliers.is_empty() && self.outliers.binary_search(&k).is_ok()
    }
    /// No rule, no GNC: plain least squares.
    pub fn is_plain(&self) -> bool {
        self.rules.is_empty() && self.gnc.is_none() && !self.auto
    }
    /// The kernel on factor `f`: the last rule that selects it, else none.
    #[inline]
    pub fn kernel_for(&self, f: &Factor) -> RobustKernel {
        if self.rules.is_empty() {
            return RobustKernel::None;
        }
        self.rules
            .iter()
            .rev()
            .find(|(sel, _)| sel.matches(f))
            .map(|(_, k)| *k)
            .unwrap_or(RobustKernel::None)
    }
    /// Whether any factor has a switch variable.
    pub fn has_switches(&self) -> bool {
        self.rules
            .iter()
            .any(|(_, k)| matches!(k, RobustKernel::Switchable(_)))
    }
    /// Parse `SELECTOR:KERNEL[:PARAM]`, e.g. `all:huber:1.345`, `loops:dcs:1`, `point:switchable`.
    pub fn parse_rule(s: &str) -> Result<(Selector, RobustKernel), String> {
        let (sel, kernel) = s
            .split_once(':')
            .ok_or_else(|| format!("expected KIND:KERNEL[:PARAM], got '{s}'"))?;
        Ok((Selector::parse(sel)?, RobustKernel::parse(kernel)?))
    }
    /// The configuration of one `--robust` value.
    pub fn parse(s: &str) -> Result<Self, String> {
        let mut config = Self::default();
        config.add(s)?;
        Ok(config)
    }
    /// Parse one `--robust` value: a rule, `gnc[:tls|:gm][:C]` or `auto`, into `self`.
    pub fn add(&mut self, s: &str) -> Result<(), String> {
        let s = s.trim();
        if s == "auto" {
            self.auto = true;
            return Ok(());
        }
        if s == "gnc" || s.starts_with("gnc:") {
            self.gnc = Some(parse_gnc(s)?);
            return Ok(());
        }
        self.rules.push(Self::parse_rule(s)?);
        Ok(())
    }
}

fn parse_gnc(s: &str) -> Result<GncOptions, String> {
    let mut parts = s.split(':').skip(1);
    let mut options = GncOptions::default();
    match parts.next() {
        None | Some("tls") => {}
        Some("gm") => options.loss = GncLoss::GemanMcClure,
        Some(other) => return Err(format!("unknown GNC loss '{other}' (expected tls or gm)")),
    }
    if let Some(p) = parts.next() {
        match p.parse::<f64>() {
            Ok(v) if crate::factors::noise::KERNEL_PARAMETER_RANGE.contains(&v) => {
                options.threshold = Some(v)
            }
            _ => {
                return Err(format!(
                    "GNC threshold must be a number in [1e-6, 1e6], got '{p}'"
                ));
            }
        }
    }
    if parts.next().is_some() {
        return Err(format!("expected gnc[:tls|:gm][:THRESHOLD], got '{s}'"));
    }
    Ok(options)
}

/// The robust state of a solve beside the estimate: switch values and GNC weights, one per factor each (an
/// empty vector when not in use), and the factors pruned from the system.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FactorWeights {
    /// σ of each factor with a switch; NaN for the others.
    pub switches: Vec<f64>,
    /// GNC's weight of each factor (1 for known inliers).
    pub gnc: Vec<f64>,
    /// A kernel on every [`outlier_prone`] factor in place of its rule (`--robust auto`'s warm phase).
    pub warm: Option<RobustKernel>,
}

impl FactorWeights {
    /// The starting state for `problem`: every switch at 1 (its prior), every GNC weight at 1.
    pub fn new(problem: &Problem, robust: &RobustConfig) -> Self {
        let switches = if robust.has_switches() {
            problem
                .factors
                .iter()
                .map(|f| match robust.kernel_for(f) {
                    RobustKernel::Switchable(_) => 1.0,
                    _ => f64::NAN,
                })
                .collect()
        } else {
            Vec::new()
        };
        Self {
            switches,
            gnc: Vec::new(),
            warm: None,
        }
    }
}

/// What one factor with squared error `s` adds: its cost, the weights of `JᵀΩJ` and of `g = JᵀΩe`, and the
/// rank-one correction `−rank1 · g gᵀ` of an eliminated switch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Term {
    /// The factor's robust cost (what χ² sums for it).
    pub cost: f64,
    /// Weight on the factor's `JᵀΩJ` in `Ω`.
    pub w_h: f64,
    /// Weight on the factor's gradient `g = JᵀΩe` in `b`.
    pub w_b: f64,
    /// Coefficient of the rank-one correction `−rank1 · g gᵀ` to `Ω` (0 except for switchable constraints).
    pub rank1: f64,
}

/// The term of factor `k` (`f`) at squared error `s`.
#[inline]
pub fn term(robust: &RobustConfig, weights: &FactorWeights, k: usize, f: &Factor, s: f64) -> Term {
    if robust.is_known_outlier(k) {
        return Term {
            cost: 0.0,
            w_h: 0.0,
            w_b: 0.0,
            rank1: 0.0,
        };
    }
    if robust.is_known_inlier(k) {
        return Term {
            cost: s,
            w_h: 1.0,
            w_b: 1.0,
            rank1: 0.0,
        };
    }
    let gnc = weights.gnc.get(k).copied().unwrap_or(1.0);
    let kernel = match weights.warm {
        Some(warm) if outlier_prone(f) => warm,
        _ => robust.kernel_for(f),
    };
    match kernel {
        RobustKernel::Switchable(phi) => {
            let sigma = weights.switches[k];
            let a = s + phi;
            Term {
                cost: gnc * (sigma * sigma * s + phi * (1.0 - sigma) * (1.0 - sigma)),
                w_h: gnc * sigma * sigma,
                w_b: gnc * sigma * phi / a,
                rank1: gnc * sigma * sigma / a,
            }
        }
        kernel => {
            let (rho, w) = kernel.rho(s);
            Term {
                cost: gnc * rho,
                w_h: gnc * w,
                w_b: gnc * w,
                rank1: 0.0,
            }
        }
    }
}

/// The robust cost of factor `k` at `values`.
#[inline]
pub fn factor_cost(
    problem: &Problem,
    robust: &RobustConfig,
    weights: &FactorWeights,
    k: usize,
    values: &Values,
) -> f64 {
    let f = &problem.factors[k];
    term(robust, weights, k, f, f.chi2(values)).cost
}

/// The robust cost summed over all factors at `values`: what the optimizers minimise.
pub fn total_cost(
    problem: &Problem,
    robust: &RobustConfig,
    weights: &FactorWeights,
    values: &Values,
) -> f64 {
    (0..problem.factors.len())
        .map(|k| factor_cost(problem, robust, weights, k, values))
        .sum()
}

/// The switches after the step `delta` (over `layout`) from `values`: each eliminated switch recovered from
/// the step of its factor's variables, `δσ = −(b_σ + σ gᵀδx) / (s + Φ)`, and clamped to `[0, 1]`.
pub fn switch_step(
    problem: &Problem,
    robust: &RobustConfig,
    weights: &FactorWeights,
    layout: &super::linear_system::Layout,
    values: &Values,
    delta: &[f64],
) -> Vec<f64> {
    let mut out = weights.switches.clone();
    for (k, sigma) in out.iter_mut().enumerate() {
        if sigma.is_nan() {
            continue;
        }
        let f = &problem.factors[k];
        let RobustKernel::Switchable(phi) = robust.kernel_for(f) else {
            continue;
        };
        let lin = f.linearize(values);
        let info = f.information();
        let s = info.mahalanobis2(&lin.e);
        // J δx, then gᵀδx = (Ωe)ᵀ (J δx).
        let mut jdx = [0.0; 3];
        for v in 0..lin.nvars {
            let Some(b) = layout.block(lin.vars[v]) else {
                continue;
            };
            let o = layout.offset[b];
            for (r, out) in jdx.iter_mut().enumerate().take(lin.dim) {
                for c in 0..lin.vars[v].dim() {
                    *out += lin.jac[v][r][c] * delta[o + c];
                }
            }
        }
        let mut g_dx = 0.0;
        for r in 0..lin.dim {
            for c in 0..lin.dim {
                g_dx += lin.e[r] * info.get(r, c) * jdx[c];
            }
        }
        let b_sigma = *sigma * s - phi * (1.0 - *sigma);
        *sigma = (*sigma - (b_sigma + *sigma * g_dx) / (s + phi)).clamp(0.0, 1.0);
    }
    out
}

/// Each factor's final weight, where it is not 1 by construction: `ρ'(s)` of its kernel, `σ²` of its switch,
/// or its GNC weight (times its kernel's). `None` for plain least squares.
pub fn final_weights(
    problem: &Problem,
    robust: &RobustConfig,
    weights: &FactorWeights,
    values: &Values,
) -> Option<Vec<f64>> {
    if robust.rules.is_empty() && weights.gnc.is_empty() && weights.warm.is_none() {
        return None;
    }
    let w = (0..problem.factors.len())
        .map(|k| {
            let f = &problem.factors[k];
            term(robust, weights, k, f, f.chi2(values)).w_h
        })
        .collect();
    Some(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selectors_and_rules_parse() {
        let mut r = RobustConfig::default();
        r.add("loops:dcs:2").unwrap();
        r.add("point:switchable").unwrap();
        r.add("gnc:gm:3").unwrap();
        assert_eq!(r.rules[0], (Selector::Loops, RobustKernel::Dcs(2.0)));
        assert_eq!(
            r.rules[1],
            (
                Selector::Kind(FactorKind::Point),
                RobustKernel::Switchable(1.0)
            )
        );
        let g = r.gnc.unwrap();
        assert_eq!((g.loss, g.threshold), (GncLoss::GemanMcClure, Some(3.0)));
        assert!(r.add("gnc:bogus").is_err());
        assert!(r.add("gnc:tls:0").is_err());
        assert!(r.add("nowhere:huber").unwrap_err().contains("loops"));
        r.add("auto").unwrap();
        assert!(r.auto);
    }

    /// With its switch at the optimum `σ* = Φ/(Φ + s)`, a switchable term equals Geman-McClure with `c² = Φ`
    /// (the closed form Agarwal et al. derive), and the eliminated system's gradient weight is GM's `ρ'`.
    #[test]
    fn switch_at_its_optimum_is_geman_mcclure() {
        let phi: f64 = 2.5;
        for s in [0.1, 1.0, 7.0, 300.0] {
            let sigma = phi / (phi + s);
            let cost = sigma * sigma * s + phi * (1.0 - sigma) * (1.0 - sigma);
            let (rho, w) = RobustKernel::GemanMcClure(phi.sqrt()).rho(s);
            assert!((cost - rho).abs() < 1e-12 * rho.max(1.0));
            assert!((sigma * phi / (s + phi) - w).abs() < 1e-12_f64);
        }
    }
}
