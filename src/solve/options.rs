//! What the optimizer is asked to do: the method, the linear solver, the stopping tests, and each method's
//! own settings.

pub use super::robust::RobustConfig;
use serde::Serialize;

/// Which step the optimizer takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Algorithm {
    /// Gauss-Newton: the full step `Ω δ = ξ`, undamped.
    GaussNewton,
    /// Levenberg-Marquardt: the step of `(Ω + λD) δ = ξ`, `λ` adapted by the gain ratio ([`LmOptions`]).
    LevenbergMarquardt,
    /// Powell's dogleg trust region.
    Dogleg,
    /// Thrun's GraphSLAM: Gauss-Newton steps with the landmarks eliminated ([`LinearSolver::Schur`]) and the
    /// lab's state-change test ([`Options::for_algorithm`] gives its defaults).
    Graphslam,
}

impl Algorithm {
    /// The name `--algorithm` takes and reports print: `gauss-newton`, `levenberg-marquardt`, …
    pub fn name(&self) -> &'static str {
        match self {
            Algorithm::GaussNewton => "gauss-newton",
            Algorithm::LevenbergMarquardt => "levenberg-marquardt",
            Algorithm::Dogleg => "dogleg",
            Algorithm::Graphslam => "graphslam",
        }
    }
}

/// How `Ω δ = ξ` is solved; every method works with either.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum LinearSolver {
    /// Sparse Cholesky of the full system.
    Cholesky,
    /// Thrun's reduce → solve → recover: the Schur complement of the landmark blocks, a Cholesky of the pose
    /// system, then each landmark from its own 2×2 block ([`super::graphslam`]).
    Schur,
}

impl LinearSolver {
    /// The solver's name on the command line and in reports: `cholesky` or `schur`.
    pub fn name(&self) -> &'static str {
        match self {
            LinearSolver::Cholesky => "cholesky",
            LinearSolver::Schur => "schur",
        }
    }
}

/// Levenberg-Marquardt's damping matrix `D` in `(Ω + λD) δ = ξ`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum LmDamping {
    /// `D = diag(Ω)` (Marquardt; Ceres' default): invariant to the units of each unknown.
    Marquardt,
    /// `D = I` (g2o's `OptimizationAlgorithmLevenberg`).
    Identity,
}

/// Levenberg-Marquardt's settings ([`super::levenberg_marquardt`]).
#[derive(Debug, Clone, PartialEq)]
pub struct LmOptions {
    /// How the damping scales with each unknown.
    pub damping: LmDamping,
    /// With [`LmDamping::Marquardt`]: initial λ (relative to the diagonal).
    pub initial_lambda: f64,
    /// With [`LmDamping::Identity`]: initial λ = `tau` × largest diagonal entry of Ω (g2o's τ = 1e-5).
    pub tau: f64,
    /// Rejected steps tried per iteration before giving up (g2o: 10).
    pub max_trials: usize,
    /// With [`LmDamping::Marquardt`]: take Newton's steps (the residuals' curvature added to `JᵀΩJ`, where
    /// the models give it) once Gauss-Newton's model keeps mispredicting small steps
    /// ([`super::levenberg_marquardt`]).
    pub newton: bool,
}

impl Default for LmOptions {
    fn default() -> Self {
        Self {
            damping: LmDamping::Marquardt,
            initial_lambda: 1e-8,
            tau: 1e-5,
            max_trials: 10,
            newton: true,
        }
    }
}

/// Dogleg's settings ([`super::dogleg`]).
#[derive(Debug, Clone, PartialEq)]
pub struct DoglegOptions {
    /// Initial trust-region radius Δ (in the units of the state; GTSAM's default 1).
    pub initial_radius: f64,
    /// Rejected steps (each halving Δ) per iteration before giving up.
    pub max_trials: usize,
    /// Give up when Δ falls below this.
    pub min_radius: f64,
}

impl Default for DoglegOptions {
    fn default() -> Self {
        Self {
            initial_radius: 1.0,
            max_trials: 20,
            min_radius: 1e-12,
        }
    }
}

/// Solver settings. `Default` gives g2o-like behaviour for files (LM, Cholesky, 100 iterations).
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Which step to take.
    pub algorithm: Algorithm,
    /// How each step's linear system is solved. [`Algorithm::Graphslam`] always uses [`LinearSolver::Schur`].
    pub linear_solver: LinearSolver,
    /// Stop after this many iterations (the result then says not converged).
    pub max_iterations: usize,
    /// Stop when χ² decreases by less than this fraction in an (accepted) iteration.
    pub relative_decrease: f64,
    /// Stop when the step's largest coordinate is below this.
    pub step_tolerance: f64,
    /// The lab's test: stop when the largest change of the state is below this (`None`: not used).
    pub state_tolerance: Option<f64>,
    /// Robust kernels and graduated non-convexity; the default is plain least squares.
    pub robust: RobustConfig,
    /// From this many entries of the Cholesky factor on, the full Cholesky holds `L` in single precision
    /// and refines its steps to double ([`super::mixed`]; default [`super::mixed::MIN_FACTOR_LEN`]:
    /// 10⁶-pose worlds; `usize::MAX`: never).
    pub single_precision_from: usize,
    /// Keep every iterate in the trace (for per-iteration error against ground truth).
    pub record_estimates: bool,
    /// With robust kernels: after the robust solve, solve again without kernels from its estimate. The kernels
    /// get the estimate past measurements that a bad start puts far off (Victoria Park from odometry); the
    /// plain pass then finds the least-squares minimum, whose χ² compares with other tools'.
    pub refine: bool,
    /// Levenberg-Marquardt's settings (used by [`Algorithm::LevenbergMarquardt`]).
    pub lm: LmOptions,
    /// Powell's dogleg's settings (used by [`Algorithm::Dogleg`]).
    pub dogleg: DoglegOptions,
    /// Called after every recorded iteration (a progress display); nothing by default.
    pub progress: Progress,
}

/// A callback the driver calls with each iteration's row as soon as it is recorded ([`Options::progress`]).
/// Two are equal when both are empty or both hold the same callback.
#[derive(Clone, Default)]
pub struct Progress(Option<std::sync::Arc<ProgressFn>>);

/// What [`Progress`] calls.
pub type ProgressFn = dyn Fn(&super::Iteration) + Send + Sync;

impl Progress {
    /// A progress that calls `f` with each iteration's row as soon as the driver records it.
    pub fn new(f: impl Fn(&super::Iteration) + Send + Sync + 'static) -> Self {
        Self(Some(std::sync::Arc::new(f)))
    }
    /// Tell the callback, if any, about `it`.
    pub fn report(&self, it: &super::Iteration) {
        if let Some(f) = &self.0 {
            f(it);
        }
    }
}

impl PartialEq for Progress {
    fn eq(&self, other: &Self) -> bool {
        match (&self.0, &other.0) {
            (None, None) => true,
            (Some(a), Some(b)) => std::sync::Arc::ptr_eq(a, b),
            _ => false,
        }
    }
}

impl std::fmt::Debug for Progress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() {
            "Progress(callback)"
        } else {
            "Progress(none)"
        })
    }
}

impl Default for Options {
    fn default() -> Self {
        Self {
            algorithm: Algorithm::LevenbergMarquardt,
            linear_solver: LinearSolver::Cholesky,
            max_iterations: 100,
            relative_decrease: 1e-6,
            step_tolerance: 1e-10,
            state_tolerance: None,
            robust: RobustConfig::default(),
            single_precision_from: super::mixed::MIN_FACTOR_LEN,
            record_estimates: false,
            refine: false,
            lm: LmOptions::default(),
            dogleg: DoglegOptions::default(),
            progress: Progress::default(),
        }
    }
}

impl Options {
    /// The lab's iteration limit for [`Algorithm::Graphslam`] (and the lab's runs).
    pub const LAB_MAX_ITERATIONS: usize = 20;
    /// The lab's state-change tolerance (m, rad).
    pub const LAB_STATE_TOLERANCE: f64 = 1e-4;

    /// The defaults for `algorithm`: [`Algorithm::Graphslam`] gets the lab's test (20 iterations, state
    /// change below 1e-4) and the Schur solver; the others the file defaults of [`Options::default`].
    pub fn for_algorithm(algorithm: Algorithm) -> Self {
        match algorithm {
            Algorithm::Graphslam => Self {
                algorithm,
                linear_solver: LinearSolver::Schur,
                max_iterations: Self::LAB_MAX_ITERATIONS,
                state_tolerance: Some(Self::LAB_STATE_TOLERANCE),
                ..Self::default()
            },
            _ => Self {
                algorithm,
                ..Self::default()
            },
        }
    }

    /// The linear solver actually used: GraphSLAM is defined by its reduction.
    pub fn effective_linear_solver(&self) -> LinearSolver {
        match self.algorithm {
            Algorithm::Graphslam => LinearSolver::Schur,
            _ => self.linear_solver,
        }
    }
}
