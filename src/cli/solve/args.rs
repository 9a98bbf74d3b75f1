//! `solve`'s command line: its flags, their parsers, and the solver options they give.

use crate::cli::{in_range, parse_number, parse_sigma, parse_sigmas};
use clap::{Args, ValueEnum};
use graphslam::assoc::{AssocError, Method};
use graphslam::io::noise_format::NoiseFormat;
use graphslam::io::trajectory::TrajectoryFormat;
use graphslam::io::{Format, RangeBias, ReadReport};
use graphslam::output::Inputs;
use graphslam::sighting::{Sightings, hide_ids};
use graphslam::solve::chordal::InitMethod;
use graphslam::solve::covariance::TableFormat;
use graphslam::solve::vce::Grouping;
use graphslam::solve::{Algorithm, LinearSolver, LmDamping, LmOptions, Options, RobustConfig};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum AlgorithmArg {
    #[value(alias = "gn")]
    GaussNewton,
    #[value(alias = "lm")]
    LevenbergMarquardt,
    /// Powell's dogleg trust region.
    Dogleg,
    /// Thrun's GraphSLAM: reduce the landmarks, solve the poses, recover the landmarks.
    Graphslam,
}

impl From<AlgorithmArg> for Algorithm {
    fn from(a: AlgorithmArg) -> Self {
        match a {
            AlgorithmArg::GaussNewton => Algorithm::GaussNewton,
            AlgorithmArg::LevenbergMarquardt => Algorithm::LevenbergMarquardt,
            AlgorithmArg::Dogleg => Algorithm::Dogleg,
            AlgorithmArg::Graphslam => Algorithm::Graphslam,
        }
    }
}

#[derive(Debug, Args)]
pub struct SolveArgs {
    /// The graph file.
    pub file: PathBuf,
    /// File format: auto (by folder contents, file name, extension, then first tag), g2o, toro, gtsam,
    /// plaza, utias, freiburg. FILE may be the main file of a multi-file set (Plaza1_DR.txt,
    /// sensor_data.dat) or its folder (utias_mrclam1/).
    #[arg(long, default_value = "auto", value_parser = parse_format, help_heading = "Input")]
    pub format: Format,
    /// Skip lines whose tag graphslam does not model (counted and reported) instead of failing.
    #[arg(long, help_heading = "Input")]
    pub skip_unknown: bool,
    /// Layout of the six noise numbers of EDGE2 / ODOMETRY lines, as GTSAM's load2D names them: toro
    /// (information, TORO's order), graph (covariance, TORO's order), g2o (information, row by row), cov
    /// (covariance, row by row), auto (GTSAM's guess from the zero pattern, line by line) [default: toro for
    /// TORO files, graph/cov for GTSAM text]
    #[arg(long, value_parser = parse_noise_format, help_heading = "Input")]
    pub noise_format: Option<NoiseFormat>,
    /// Range-only data (Plaza): estimate a range offset: none, shared (one for the sensor) or per-beacon.
    #[arg(long, default_value = "none", value_parser = parse_range_bias, help_heading = "Real data sets")]
    pub range_bias: RangeBias,
    /// Odometry noise σx,σy,σθ of one step (Plaza, Freiburg) or of one second (UTIAS) [default: the reader's].
    #[arg(long, value_parser = parse_sigmas::<3>, allow_hyphen_values = true, help_heading = "Real data sets")]
    pub odometry_noise: Option<[f64; 3]>,
    /// Range noise σ (m) of range-only or range-bearing readings [default: the reader's].
    #[arg(long, value_parser = parse_sigma, allow_hyphen_values = true, help_heading = "Real data sets")]
    pub range_sigma: Option<f64>,
    /// Bearing noise σ (rad) of range-bearing readings [default: the reader's].
    #[arg(long, value_parser = parse_sigma, allow_hyphen_values = true, help_heading = "Real data sets")]
    pub bearing_sigma: Option<f64>,
    /// Plaza: a known range scale (calibration) in [1e-6, 1e6]; each range z is used as z / SCALE.
    #[arg(long, value_parser = parse_scale, allow_hyphen_values = true, help_heading = "Real data sets")]
    pub range_scale: Option<f64>,
    /// Plaza: estimate a range scale s as a variable (z = s·r + b), beside any --range-bias offset.
    #[arg(long, help_heading = "Real data sets")]
    pub estimate_range_scale: bool,
    /// Optimizer.
    #[arg(
        long,
        value_enum,
        default_value = "levenberg-marquardt",
        help_heading = "Solver"
    )]
    pub algorithm: AlgorithmArg,
    /// How each step's linear system is solved: cholesky (the full system) or schur (Thrun's reduction:
    /// eliminate the landmarks, solve the poses, recover the landmarks) [default: cholesky; graphslam is
    /// always schur].
    #[arg(long, value_enum, help_heading = "Solver")]
    pub linear_solver: Option<LinearSolverArg>,
    /// The precision of the full Cholesky's factor where faer factorizes it (large or dense systems; small
    /// pose graphs are factorized in place in double): auto (single from 5·10⁷ entries of L: half the
    /// memory, each step refined to double by conjugate gradients), double, or single.
    #[arg(long, value_enum, default_value = "auto", help_heading = "Solver")]
    pub factor_precision: PrecisionArg,
    /// Iteration limit [default: the solver's; the lab's for graphslam].
    #[arg(long, help_heading = "Solver")]
    pub max_iterations: Option<usize>,
    /// The lab's convergence test: stop when no coordinate changes by more than this (m, rad), in
    /// [1e-15, 1e6] [default for graphslam: the lab's; otherwise the relative-decrease and step tests apply].
    #[arg(long, value_parser = parse_tolerance, allow_hyphen_values = true, help_heading = "Solver")]
    pub tolerance: Option<f64>,
    /// Stop when χ² decreases by less than this fraction in an iteration (for LM and dogleg, a step that
    /// did at least a quarter of what its model predicted), in [1e-15, 1e6] [default: the solver's].
    #[arg(long, value_parser = parse_tolerance, allow_hyphen_values = true, help_heading = "Solver")]
    pub relative_decrease: Option<f64>,
    /// Levenberg-Marquardt damping: marquardt (λ·diag Ω, scale-free) or identity (λI, as g2o).
    #[arg(long, value_enum, default_value = "marquardt", help_heading = "Solver")]
    pub lm_damping: DampingArg,
    /// Levenberg-Marquardt: keep to Gauss-Newton's model, never switching to Newton's steps (by default
    /// the residuals' curvature joins the system once Gauss-Newton's model keeps mispredicting small
    /// steps, as where residuals stay large at the minimum)
    #[arg(long, help_heading = "Solver")]
    pub no_newton: bool,
    /// Robust estimation, repeatable. `auto`: graduated non-convexity (TLS) on loop closures, sightings and
    /// absolute signals, odometry known inliers, from a dynamic-covariance-scaling start (see the README).
    /// `gnc[:tls|:gm][:C]`: graduated non-convexity on the same factors. `SEL:KERNEL[:PARAM]`: a kernel on
    /// the factors SEL selects: all, loops (relative poses between non-consecutive poses), sightings, or a
    /// kind (between, point, pose-prior, landmark-prior, odometry, range-bearing, gps, compass, gyro, range,
    /// bearing). Kernels: none, huber, cauchy, tukey, gm (Geman-McClure) (parameter: threshold on the
    /// whitened error √(eᵀΩe)), dcs (Φ, on eᵀΩe), switchable (switch-prior information Φ); all in
    /// [1e-6, 1e6]. E.g. loops:dcs:1, all:huber:1.345.
    #[arg(long, value_parser = parse_robust, help_heading = "Solver")]
    pub robust: Vec<String>,
    /// With --robust: then solve again without kernels from the robust estimate (reports the plain χ²).
    #[arg(long, help_heading = "Solver")]
    pub refine: bool,
    /// With --robust: leave rejected range-bearing and point sightings rejected. By default each is tried
    /// against the other landmarks, moved when exactly one explains it (innovation distance within χ²₂ at
    /// 0.99; where several do, judged again with the pose–landmark cross-covariance; its own landmark alone
    /// within χ²₂ at 1 − 0.01/n restores it), and the graph is solved again (a wrong landmark id corrected
    /// instead of only dropped).
    #[arg(long, help_heading = "Solver")]
    pub no_reassociate: bool,
    /// With --robust auto: keep every loop closure TLS accepted. By default those whose deleted residual
    /// (the drop in χ² without them, scaled by the closures' own spread) stands far above the rest are held
    /// out and the graph is solved again: a false closure the start happened to fit.
    #[arg(long, help_heading = "Solver")]
    pub no_audit: bool,
    /// Where to start: auto (with loop closures and no --robust, the lower-χ² of file and chordal; file
    /// otherwise), file (the file's estimate), odometry (compose the consecutive relative poses only),
    /// spanning-tree (compose the relative-pose factors again from the gauge), chordal (headings by the
    /// chordal relaxation, then positions; for long paths whose composed odometry is far off). Landmarks
    /// follow from their first sightings.
    #[arg(long, default_value = "auto", value_parser = parse_init, help_heading = "Solver")]
    pub init: InitMethod,
    /// Override the motion noise R of control factors: σx,σy,σθ (m, m, rad).
    #[arg(long, value_parser = parse_sigmas::<3>, allow_hyphen_values = true, help_heading = "Noise (lab files)")]
    pub motion_noise: Option<[f64; 3]>,
    /// Override the measurement noise Q of range-bearing sightings: σr,σb (m, rad).
    #[arg(long, value_parser = parse_sigmas::<2>, allow_hyphen_values = true, help_heading = "Noise (lab files)")]
    pub measurement_noise: Option<[f64; 2]>,
    /// Estimate each factor kind's noise scale from its residuals (variance component estimation, iterated
    /// with the solve until the scales settle) and report it: per residual component where the information
    /// is diagonal (component, the default) or one scale per kind (kind). -o writes the estimated noise.
    #[arg(long, value_enum, num_args = 0..=1, default_missing_value = "component", help_heading = "Noise (lab files)")]
    pub estimate_noise: Option<GroupingArg>,
    /// Write the solved graph here (format by extension: .graph is TORO, otherwise g2o).
    #[arg(long, short, help_heading = "Output")]
    pub output: Option<PathBuf>,
    /// Write figures here: the map, χ² (and error, with ground truth) per iteration, the pattern of Ω.
    #[arg(long, help_heading = "Output")]
    pub figures: Option<PathBuf>,
    /// Write each pose's and landmark's marginal covariance at the solution here (.json or .csv; upper
    /// triangle: xx, xy, xθ, yy, yθ, θθ of a pose, xx, xy, yy of a landmark; by selected inversion of Ω).
    #[arg(long, value_parser = parse_covariances, help_heading = "Output")]
    pub covariances: Option<PathBuf>,
    /// Write the estimated trajectory here for trajectory tools such as evo (.tum, .kitti or .csv): each pose
    /// stamped with its time where the data have one (Plaza, UTIAS), with its index otherwise.
    #[arg(long, value_parser = parse_trajectory, help_heading = "Output")]
    pub trajectory: Option<PathBuf>,
    /// Write the ground truth's trajectory here (same formats and stamps; poses without a truth left out,
    /// and with a .kitti --trajectory, which has no stamps, left out of that file too).
    #[arg(long, value_parser = parse_trajectory, help_heading = "Output")]
    pub truth_trajectory: Option<PathBuf>,
    /// Print one JSON object on stdout instead of the table.
    #[arg(long, help_heading = "Output")]
    pub json: bool,
    /// After the solve, diagnose the run (χ² per kind, worst factors, outliers, weak variables, condition,
    /// and for a failed run the likely cause with the fix to try); see `graphslam diagnose`.
    #[arg(long, help_heading = "Output")]
    pub diagnose: bool,
    /// Drop the landmark ids of the file's sightings (range-bearing, or points in the robot frame) and find
    /// the landmarks by data association (the ids are kept to score it).
    #[arg(long, help_heading = "Data association")]
    pub hide_ids: bool,
    /// Data association: none (ids as given), nn (Mahalanobis-gated nearest neighbour) or jcbb (joint
    /// compatibility on ambiguous poses) [default: none when the sightings have ids, jcbb when they have
    /// none]. nn or jcbb on a file with ids drops them, as --hide-ids.
    #[arg(long, value_enum, help_heading = "Data association")]
    pub associate: Option<AssociateArg>,
    /// Individual compatibility gate: the probability mass of the χ²₂ region a sighting's innovation must
    /// fall in, in [0.5, 0.999999] [default: 0.99, i.e. eᵀS⁻¹e ≤ 9.21].
    #[arg(long, value_parser = parse_probability, help_heading = "Data association")]
    pub gate: Option<f64>,
    /// Thrun's correspondence test: merge two landmarks when the probability of their difference under
    /// "one landmark", exp(−dᵀΣ_d⁻¹d/2), is at least P, in [1e-12, 1] [default: 0.01].
    #[arg(long, value_name = "P", value_parser = parse_merge_threshold, help_heading = "Data association")]
    pub merge_threshold: Option<f64>,
    /// Solve the graph so far every N poses during association, in [1, 10⁶] [default: 25].
    #[arg(long, value_name = "N", value_parser = parse_solve_every, help_heading = "Data association")]
    pub solve_every: Option<usize>,
    /// Allow -o, --figures and --covariances to overwrite the input or files of its data set (still written atomically).
    #[arg(long, help_heading = "Output")]
    pub force: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AssociateArg {
    None,
    Nn,
    Jcbb,
}

pub(crate) fn parse_probability(s: &str) -> Result<f64, String> {
    in_range(parse_number(s)?, &(0.5..=0.999999), "the gate probability")
}

pub(crate) fn parse_merge_threshold(s: &str) -> Result<f64, String> {
    in_range(parse_number(s)?, &(1e-12..=1.0), "the merge threshold")
}

pub(crate) fn parse_solve_every(s: &str) -> Result<usize, String> {
    let n: usize = s
        .trim()
        .parse()
        .map_err(|_| format!("'{}' is not a whole number", s.trim()))?;
    if (1..=1_000_000).contains(&n) {
        Ok(n)
    } else {
        Err(format!("--solve-every must be in [1, 1000000], got {n}"))
    }
}

/// The association method the flags and the file ask for (`None`: ids as given), with the file's
/// anonymous sightings and those whose ids were dropped.
pub(crate) fn association(
    args: &SolveArgs,
    problem: &mut graphslam::Problem,
    read: &ReadReport,
) -> Result<Option<(Method, Sightings)>, Box<dyn std::error::Error>> {
    let mut sightings = read.sightings.clone();
    let drop =
        args.hide_ids || matches!(args.associate, Some(AssociateArg::Nn | AssociateArg::Jcbb));
    if drop {
        let (rest, dropped) = hide_ids(problem).map_err(|e| at_file(&args.file, e))?;
        *problem = rest;
        sightings.list.extend(dropped.list);
        sightings.true_landmarks.extend(dropped.true_landmarks);
    }
    let method = match args.associate {
        Some(AssociateArg::None) if drop => {
            return Err(Box::new(crate::cli::UsageError(
                "--hide-ids drops the ids, so --associate none has nothing to go by; use nn or jcbb".into(),
            )));
        }
        Some(AssociateArg::None) if !sightings.is_empty() => {
            return Err(format!(
                "{}: --associate none: {} sightings have no landmark id; use nn or jcbb",
                args.file.display(),
                sightings.list.len()
            )
            .into());
        }
        Some(AssociateArg::None) => return Ok(None),
        Some(AssociateArg::Nn) => Method::Nn,
        Some(AssociateArg::Jcbb) => Method::Jcbb,
        None if args.hide_ids || !sightings.is_empty() => Method::Jcbb,
        None => return Ok(None),
    };
    if sightings.is_empty() {
        return Err(format!("{}: {}", args.file.display(), AssocError::NoSightings).into());
    }
    Ok(Some((method, sightings)))
}

pub(crate) fn at_file(file: &Path, e: impl std::fmt::Display) -> String {
    format!("{}: {e}", file.display())
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum GroupingArg {
    Component,
    Kind,
}

impl From<GroupingArg> for Grouping {
    fn from(g: GroupingArg) -> Self {
        match g {
            GroupingArg::Component => Grouping::Component,
            GroupingArg::Kind => Grouping::Kind,
        }
    }
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum LinearSolverArg {
    Cholesky,
    Schur,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum PrecisionArg {
    Auto,
    Double,
    Single,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum DampingArg {
    Marquardt,
    Identity,
}

/// Tolerances and thresholds: positive, at least 1e-15 (below that no f64 change is measurable).
pub(crate) fn parse_tolerance(s: &str) -> Result<f64, String> {
    in_range(parse_number(s)?, &(1e-15..=1e6), "the tolerance")
}

pub(crate) fn parse_scale(s: &str) -> Result<f64, String> {
    in_range(parse_number(s)?, &(1e-6..=1e6), "the range scale")
}

/// One `--robust` value, checked by the library's parser (which refuses a parameter outside
/// `factors::noise::KERNEL_PARAMETER_RANGE`).
pub(crate) fn parse_robust(s: &str) -> Result<String, String> {
    RobustConfig::default().add(s)?;
    Ok(s.to_string())
}

/// The robust configuration of all `--robust` values, in order.
pub(crate) fn robust_config(values: &[String]) -> RobustConfig {
    let mut config = RobustConfig::default();
    for v in values {
        config.add(v).expect("checked by parse_robust");
    }
    config
}

pub(crate) fn parse_noise_format(s: &str) -> Result<NoiseFormat, String> {
    NoiseFormat::parse(s.trim()).ok_or_else(|| {
        let names: Vec<_> = NoiseFormat::ALL.iter().map(|f| f.name()).collect();
        format!("unknown noise format '{s}' (expected {})", names.join(", "))
    })
}

pub(crate) fn parse_init(s: &str) -> Result<InitMethod, String> {
    InitMethod::parse(s.trim()).ok_or_else(|| {
        let names: Vec<_> = InitMethod::ALL.iter().map(|m| m.name()).collect();
        format!(
            "unknown initialisation '{s}' (expected {})",
            names.join(", ")
        )
    })
}

pub(crate) fn parse_format(s: &str) -> Result<Format, String> {
    Format::parse(s).ok_or_else(|| {
        format!(
            "unknown format '{s}' (expected one of: {})",
            Format::NAMES.join(", ")
        )
    })
}

pub(crate) fn parse_range_bias(s: &str) -> Result<RangeBias, String> {
    RangeBias::parse(s)
        .ok_or_else(|| format!("unknown range bias '{s}' (expected none, shared or per-beacon)"))
}

/// What -o and --figures must not overwrite: the input, and the folder of a multi-file data set (or the
/// folder given as input).
pub(crate) fn inputs(file: &Path, report: &ReadReport) -> Inputs {
    let mut folders = Vec::new();
    if file.is_dir() {
        folders.push(file.to_path_buf());
    } else if matches!(
        report.format,
        Format::Plaza | Format::Utias | Format::Freiburg
    ) && let Some(dir) = file.parent()
    {
        folders.push(if dir.as_os_str().is_empty() {
            PathBuf::from(".")
        } else {
            dir.to_path_buf()
        });
    }
    Inputs {
        files: vec![file.to_path_buf()],
        folders,
    }
}

pub(crate) fn options(args: &SolveArgs, record_estimates: bool) -> Options {
    let base =
        graphslam::lab::solve_options(args.algorithm.into(), args.max_iterations, args.tolerance);
    Options {
        relative_decrease: args.relative_decrease.unwrap_or(base.relative_decrease),
        record_estimates,
        refine: args.refine,
        single_precision_from: match args.factor_precision {
            PrecisionArg::Auto => base.single_precision_from,
            PrecisionArg::Double => usize::MAX,
            PrecisionArg::Single => 0,
        },
        linear_solver: match args.linear_solver {
            Some(LinearSolverArg::Cholesky) => LinearSolver::Cholesky,
            Some(LinearSolverArg::Schur) => LinearSolver::Schur,
            None => base.linear_solver,
        },
        lm: LmOptions {
            damping: match args.lm_damping {
                DampingArg::Marquardt => LmDamping::Marquardt,
                DampingArg::Identity => LmDamping::Identity,
            },
            newton: base.lm.newton && !args.no_newton,
            ..base.lm.clone()
        },
        robust: RobustConfig {
            no_audit: args.no_audit,
            relaxed_start: args.init == InitMethod::Auto,
            ..robust_config(&args.robust)
        },
        ..base
    }
}

/// `--trajectory FILE.tum|kitti|csv`.
pub(crate) fn parse_trajectory(s: &str) -> Result<PathBuf, String> {
    let path = PathBuf::from(s);
    match TrajectoryFormat::from_path(&path) {
        Some(_) => Ok(path),
        None => Err(format!(
            "'{s}': a trajectory file must end in .tum, .kitti or .csv"
        )),
    }
}

/// `--covariances FILE.json|csv`: the file's format.
pub(crate) fn parse_covariances(s: &str) -> Result<PathBuf, String> {
    let path = PathBuf::from(s);
    match TableFormat::from_path(&path) {
        Some(_) => Ok(path),
        None => Err(format!(
            "'{s}': the covariance file must end in .json or .csv"
        )),
    }
}
