//! `graphslam solve FILE`.

use super::progress;
use super::{CliResult, in_range, note, parse_number, parse_sigma, parse_sigmas, print_out};
use clap::{Args, ValueEnum};
use graphslam::assoc::reassociate::{ReassociateOptions, reassociate};
use graphslam::assoc::{self, AssocError, AssocOptions, AssociationReport, Method};
use graphslam::io::noise_format::NoiseFormat;
use graphslam::io::trajectory::{Selection, TrajectoryFormat, write_trajectory_path};
use graphslam::io::{self, Format, RangeBias, ReadOptions, ReadReport};
use graphslam::lab::NoiseOverride;
use graphslam::output::{self, Inputs};
use graphslam::plot;
use graphslam::report::{OutlierReport, SolveReport};
use graphslam::sighting::{Sightings, hide_ids};
use graphslam::solve::chordal::{self, InitMethod};
use graphslam::solve::covariance::{Marginals, TableFormat, write_marginals};
use graphslam::solve::gnc::GiveUp;
use graphslam::solve::vce::{self, Grouping, NoiseReport, VceOptions};
use graphslam::solve::{
    self, Algorithm, LinearSolver, LmDamping, LmOptions, Options, RobustConfig,
};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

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
    /// 0.99), and the graph is solved again (a wrong landmark id corrected instead of only dropped).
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

fn parse_probability(s: &str) -> Result<f64, String> {
    in_range(parse_number(s)?, &(0.5..=0.999999), "the gate probability")
}

fn parse_merge_threshold(s: &str) -> Result<f64, String> {
    in_range(parse_number(s)?, &(1e-12..=1.0), "the merge threshold")
}

fn parse_solve_every(s: &str) -> Result<usize, String> {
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
fn association(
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
            return Err(Box::new(super::UsageError(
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

pub(super) fn at_file(file: &Path, e: impl std::fmt::Display) -> String {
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
fn parse_tolerance(s: &str) -> Result<f64, String> {
    in_range(parse_number(s)?, &(1e-15..=1e6), "the tolerance")
}

fn parse_scale(s: &str) -> Result<f64, String> {
    in_range(parse_number(s)?, &(1e-6..=1e6), "the range scale")
}

/// One `--robust` value, checked by the library's parser (which refuses a parameter outside
/// `factors::noise::KERNEL_PARAMETER_RANGE`).
fn parse_robust(s: &str) -> Result<String, String> {
    RobustConfig::default().add(s)?;
    Ok(s.to_string())
}

/// The robust configuration of all `--robust` values, in order.
fn robust_config(values: &[String]) -> RobustConfig {
    let mut config = RobustConfig::default();
    for v in values {
        config.add(v).expect("checked by parse_robust");
    }
    config
}

fn parse_noise_format(s: &str) -> Result<NoiseFormat, String> {
    NoiseFormat::parse(s.trim()).ok_or_else(|| {
        let names: Vec<_> = NoiseFormat::ALL.iter().map(|f| f.name()).collect();
        format!("unknown noise format '{s}' (expected {})", names.join(", "))
    })
}

fn parse_init(s: &str) -> Result<InitMethod, String> {
    InitMethod::parse(s.trim()).ok_or_else(|| {
        let names: Vec<_> = InitMethod::ALL.iter().map(|m| m.name()).collect();
        format!(
            "unknown initialisation '{s}' (expected {})",
            names.join(", ")
        )
    })
}

pub(super) fn parse_format(s: &str) -> Result<Format, String> {
    Format::parse(s).ok_or_else(|| {
        format!(
            "unknown format '{s}' (expected one of: {})",
            Format::NAMES.join(", ")
        )
    })
}

fn parse_range_bias(s: &str) -> Result<RangeBias, String> {
    RangeBias::parse(s)
        .ok_or_else(|| format!("unknown range bias '{s}' (expected none, shared or per-beacon)"))
}

/// What -o and --figures must not overwrite: the input, and the folder of a multi-file data set (or the
/// folder given as input).
pub(super) fn inputs(file: &Path, report: &ReadReport) -> Inputs {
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

pub(super) fn options(args: &SolveArgs, record_estimates: bool) -> Options {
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
            ..robust_config(&args.robust)
        },
        ..base
    }
}

/// `--trajectory FILE.tum|kitti|csv`.
fn parse_trajectory(s: &str) -> Result<PathBuf, String> {
    let path = PathBuf::from(s);
    match TrajectoryFormat::from_path(&path) {
        Some(_) => Ok(path),
        None => Err(format!(
            "'{s}': a trajectory file must end in .tum, .kitti or .csv"
        )),
    }
}

/// What `solve`, `view` and `diagnose` start from ([`prepare`]).
pub(super) struct Prepared {
    /// The problem as it will be solved (sightings to associate taken out, noise overridden, initialised).
    pub problem: graphslam::Problem,
    /// What the reader reported.
    pub read: ReadReport,
    /// The lab noise written with the solved graph.
    pub noise: Option<graphslam::lab::LabNoise>,
    /// The start taken (`--init`; `auto` resolved).
    pub start: InitMethod,
    /// Time spent computing that start (s): not part of the optimizer's time.
    pub seconds_init: f64,
    /// Time spent reading the file (s).
    pub seconds_read: f64,
    /// The sightings to associate, and how, when the association runs.
    pub association: Option<(Method, Sightings)>,
}

/// Read the file (with a progress line for a long read), print the reader's warnings, refuse an overwrite
/// of the input before any work is done, take the sightings out for data association, apply the noise
/// override and the start.
pub(super) fn prepare(args: &SolveArgs) -> Result<Prepared, Box<dyn std::error::Error>> {
    let read_opts = ReadOptions {
        skip_unknown: args.skip_unknown,
        range_bias: args.range_bias,
        odometry_sigmas: args.odometry_noise,
        range_sigma: args.range_sigma,
        bearing_sigma: args.bearing_sigma,
        range_scale: args.range_scale,
        estimate_range_scale: args.estimate_range_scale,
        noise_format: args.noise_format,
    };
    let ticker = progress::reading(progress::wanted(args.json), &args.file);
    let t_read = Instant::now();
    let read = io::read_path_with_report(&args.file, args.format, &read_opts);
    let seconds_read = t_read.elapsed().as_secs_f64();
    ticker.stop();
    let (mut problem, read_report) = read?;
    for w in read_report.warnings() {
        note(&format!("warning: {}: {w}", args.file.display()));
    }
    // Refuse an overwrite before any work is done.
    let protect = inputs(&args.file, &read_report);
    if let Some(out) = &args.output {
        output::check_target(out, &protect, args.force)?;
    }
    if let Some(dir) = &args.figures {
        output::check_target(&dir.join("figure.png"), &protect, args.force)?;
    }
    for out in [&args.covariances, &args.trajectory, &args.truth_trajectory]
        .into_iter()
        .flatten()
    {
        output::check_target(out, &protect, args.force)?;
    }
    if args.truth_trajectory.is_some() && !problem.truth.as_ref().is_some_and(|t| t.has_poses()) {
        return Err(format!(
            "{}: --truth-trajectory: the file has no ground truth of the poses",
            args.file.display()
        )
        .into());
    }
    let association = association(args, &mut problem, &read_report)?;
    let noise = NoiseOverride {
        motion: args.motion_noise,
        measurement: args.measurement_noise,
    }
    .apply(&mut problem, read_report.lab_noise)?;
    let t_init = Instant::now();
    let start = match args.init {
        InitMethod::Auto => {
            let (method, values) = chordal::auto_estimate(&problem, !args.robust.is_empty())
                .map_err(|e| at_file(&args.file, e))?;
            problem.initial = values;
            method
        }
        InitMethod::File => InitMethod::File,
        method => {
            problem.initial =
                chordal::initial_estimate(&problem, method).map_err(|e| at_file(&args.file, e))?;
            method
        }
    };
    Ok(Prepared {
        problem,
        read: read_report,
        noise,
        start,
        seconds_init: t_init.elapsed().as_secs_f64(),
        seconds_read,
        association,
    })
}

pub fn run(args: SolveArgs) -> CliResult {
    let t0 = Instant::now();
    let Prepared {
        problem,
        noise,
        start,
        seconds_init,
        seconds_read,
        association,
        ..
    } = prepare(&args)?;
    let record = args.figures.is_some() && problem.truth.is_some();
    let mut opts = options(&args, record);
    let (callback, ticker) = progress::solving(progress::wanted(args.json), opts.max_iterations);
    opts.progress = callback;
    // A solver error names its variable or factor (with its line where the problem was read); the file
    // comes first, as in a reader's errors.
    let solve_options = opts;
    // The diagnosis looks at the problem as read (before any noise estimate).
    let loaded = if args.diagnose {
        problem.clone()
    } else {
        graphslam::Problem::default()
    };
    let Solved {
        problem,
        solution,
        noise,
        estimate,
        reassigned,
        assoc_report,
        assoc_drawn,
    } = solve_step(&args, problem, noise, association, &solve_options)?;
    ticker.stop();
    write_trajectories(&args, &problem, &solution)?;
    let t_write = Instant::now();
    if let Some(out) = &args.output {
        io::write_path_with_noise(out, &problem, &solution.values, noise.as_ref())
            .map_err(|e| format!("cannot write {}: {e}", out.display()))?;
    }
    let seconds_write = t_write.elapsed().as_secs_f64();
    let marginals = covariances(&args, &problem, &solution)?;
    let figures = match &args.figures {
        Some(dir) => draw(&problem, &solution, dir, marginals.as_ref(), &assoc_drawn)?,
        None => Vec::new(),
    };
    let mut report = SolveReport::new(&problem, &solution, t0.elapsed().as_secs_f64());
    report.figures = figures;
    report.init = start.name();
    report.seconds_init = seconds_init;
    report.seconds_read = seconds_read;
    report.seconds_write = seconds_write;
    report.noise_estimate = estimate;
    if let Some(o) = &mut report.outliers {
        o.reassociated = reassigned;
    }
    if args.diagnose {
        report.diagnosis = Some(graphslam::diagnose::diagnose(&loaded, &solve_options));
    }
    print_report(&args, &report, assoc_report.as_ref())?;
    Ok(ExitCode::SUCCESS)
}

/// `solve --figures DIR`: the run's figures, and the association's when one was made.
fn draw(
    problem: &graphslam::Problem,
    solution: &solve::Solution,
    dir: &Path,
    marginals: Option<&Marginals>,
    assoc_drawn: &Option<(Sightings, Vec<usize>)>,
) -> Result<Vec<PathBuf>, Box<dyn std::error::Error>> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let name = if problem.name.is_empty() {
        "graph"
    } else {
        problem.name.as_str()
    };
    let mut figures = plot::run_figures(problem, solution, name, dir, false, marginals)?;
    if let Some((sightings, assignment)) = assoc_drawn {
        figures.push(association_figure(
            problem, solution, sightings, assignment, name, dir,
        )?);
    }
    for f in &figures {
        note(&format!("wrote {}", f.display()));
    }
    Ok(figures)
}

/// The report as JSON (`--json`) or as the table, with the association's line.
fn print_report(
    args: &SolveArgs,
    report: &SolveReport,
    assoc_report: Option<&AssociationReport>,
) -> Result<(), Box<dyn std::error::Error>> {
    if args.json {
        let json = WithAssociation {
            report,
            association: assoc_report,
        };
        print_out(&format!("{}\n", serde_json::to_string(&json)?))?;
    } else {
        let mut text = table(report);
        if let Some(a) = assoc_report {
            text.push_str(&association_line(a));
        }
        print_out(&text)?;
    }
    Ok(())
}

/// The solve step of `solve` and `view`: data association when asked for (with `--measurement-noise` on
/// the anonymous sightings too), else the noise estimate when asked for, else the solve with its second
/// chance for rejected sightings.
pub(super) fn solve_step(
    args: &SolveArgs,
    problem: graphslam::Problem,
    noise: Option<graphslam::lab::LabNoise>,
    association: Option<(Method, Sightings)>,
    options: &solve::Options,
) -> Result<Solved, Box<dyn std::error::Error>> {
    let association = match (association, args.measurement_noise) {
        (Some((m, mut s)), Some(q)) => {
            // The new Q goes on the anonymous range-bearing sightings too.
            let q = graphslam::factors::Information::from_sigmas(&q)?;
            for x in &mut s.list {
                if x.factor.kind() == graphslam::factors::FactorKind::RangeBearing {
                    *x.factor.information_mut() = q;
                }
            }
            Some((m, s))
        }
        (a, _) => a,
    };
    match association {
        Some((method, sightings)) => {
            solve_associated(args, problem, noise, method, sightings, options)
        }
        None => match args.estimate_noise {
            None => solve_with_second_chance(args, problem, noise, options),
            Some(g) => solve_estimating_noise(args, problem, noise, g, options),
        },
    }
}

/// What the solve step leaves for output: the problem as finally solved (associated, rescaled or with moved
/// sightings), its solution, and what each step reports.
pub(super) struct Solved {
    pub problem: graphslam::Problem,
    pub solution: solve::Solution,
    pub noise: Option<graphslam::lab::LabNoise>,
    pub estimate: Option<vce::NoiseReport>,
    pub reassigned: Vec<graphslam::assoc::reassociate::Reassignment>,
    pub assoc_report: Option<AssociationReport>,
    pub assoc_drawn: Option<(Sightings, Vec<usize>)>,
}

impl Solved {
    fn plain(
        problem: graphslam::Problem,
        solution: solve::Solution,
        noise: Option<graphslam::lab::LabNoise>,
    ) -> Self {
        Self {
            problem,
            solution,
            noise,
            estimate: None,
            reassigned: Vec::new(),
            assoc_report: None,
            assoc_drawn: None,
        }
    }
}

/// Data association over the sightings taken out of the problem, then the solve of what it built.
fn solve_associated(
    args: &SolveArgs,
    problem: graphslam::Problem,
    noise: Option<graphslam::lab::LabNoise>,
    method: Method,
    sightings: Sightings,
    options: &solve::Options,
) -> Result<Solved, Box<dyn std::error::Error>> {
    let defaults = AssocOptions::default();
    let opts = AssocOptions {
        method,
        gate: args.gate.unwrap_or(defaults.gate),
        merge_threshold: args.merge_threshold.unwrap_or(defaults.merge_threshold),
        solve_every: args.solve_every.unwrap_or(defaults.solve_every),
        ..defaults
    };
    let a = assoc::associate(&problem, &sightings, &opts, options)
        .map_err(|e| at_file(&args.file, e))?;
    Ok(Solved {
        assoc_report: Some(a.report),
        assoc_drawn: Some((sightings, a.assignment)),
        ..Solved::plain(a.problem, a.solution, noise)
    })
}

/// The solve, then (after a robust one, unless `--no-reassociate`) the second chance for rejected sightings.
fn solve_with_second_chance(
    args: &SolveArgs,
    problem: graphslam::Problem,
    noise: Option<graphslam::lab::LabNoise>,
    options: &solve::Options,
) -> Result<Solved, Box<dyn std::error::Error>> {
    let s = solve::solve(&problem, options).map_err(|e| at_file(&args.file, e))?;
    let again = if args.no_reassociate {
        None
    } else {
        reassociate(&problem, &s, options, &ReassociateOptions::default())
            .map_err(|e| at_file(&args.file, e))?
    };
    Ok(match again {
        Some(r) => Solved {
            reassigned: r.moves,
            ..Solved::plain(r.problem, r.solution, noise)
        },
        None => Solved::plain(problem, s, noise),
    })
}

/// `--estimate-noise`: the noise scales estimated with the solve; the problem and the lab noise rescaled.
fn solve_estimating_noise(
    args: &SolveArgs,
    problem: graphslam::Problem,
    noise: Option<graphslam::lab::LabNoise>,
    grouping: GroupingArg,
    options: &solve::Options,
) -> Result<Solved, Box<dyn std::error::Error>> {
    let vce_options = VceOptions {
        grouping: grouping.into(),
        ..VceOptions::default()
    };
    let est =
        vce::estimate_noise(&problem, options, &vce_options).map_err(|e| at_file(&args.file, e))?;
    let noise = noise.map(|n| graphslam::lab::estimated_lab_noise(n, &est));
    Ok(Solved {
        estimate: Some(est.report(vce_options.grouping)),
        ..Solved::plain(est.problem, est.solution, noise)
    })
}

/// `NAME-association.png`: each sighting as a ray from its pose to where it places its landmark, coloured by
/// the landmark it was given.
fn association_figure(
    problem: &graphslam::Problem,
    solution: &solve::Solution,
    sightings: &Sightings,
    assignment: &[usize],
    name: &str,
    dir: &Path,
) -> Result<PathBuf, plot::PlotError> {
    let v = &solution.values;
    let placed: Vec<_> = sightings
        .list
        .iter()
        .zip(assignment)
        .filter(|(_, j)| **j < v.landmarks.len())
        .filter_map(|(s, &j)| match s.factor.landmark_hint(v) {
            Some((_, graphslam::factors::LandmarkHint::At(p))) => {
                let x = v.poses.get(s.pose())?;
                Some((graphslam::Point2::new(x.x, x.y), p, j))
            }
            _ => None,
        })
        .collect();
    let truth: Vec<_> = problem
        .truth
        .as_ref()
        .map(|t| t.landmarks.iter().flatten().copied().collect())
        .unwrap_or_default();
    let title = format!("{name}: sightings by assigned landmark");
    let layers = plot::AssociationLayers {
        title: &title,
        poses: &v.poses,
        landmarks: &v.landmarks,
        truth_landmarks: (!truth.is_empty()).then_some(&truth[..]),
        sightings: &placed,
    };
    let path = dir.join(format!("{name}-association.png"));
    plot::association_figure(&layers, &path)?;
    Ok(path)
}

/// The solve report with the association's beside it (`association`, absent without association).
#[derive(serde::Serialize)]
struct WithAssociation<'a> {
    #[serde(flatten)]
    report: &'a SolveReport,
    #[serde(skip_serializing_if = "Option::is_none")]
    association: Option<&'a AssociationReport>,
}

/// The association in the table: one line, and one more with the score where the truth is known.
fn association_line(a: &AssociationReport) -> String {
    let mut s = format!(
        "association ({}): {} sightings -> {} landmarks ({} created, {} merges, {} re-assignments of which {} \
         splits, {} poses through JCBB, {} incremental solves, {} rounds); front end {:.3} s, back end {:.3} s\n",
        a.method,
        a.sightings,
        a.landmarks,
        a.landmarks_created,
        a.merges,
        a.reassignments,
        a.splits,
        a.jcbb_poses,
        a.incremental_solves,
        a.rounds,
        a.seconds_front_end,
        a.seconds_back_end
    );
    if let Some(t) = &a.truth {
        s.push_str(&format!(
            "association vs true ids: {:.2} % of sightings to their true landmark ({} of {}), {} true landmarks, \
             {} false merges, {} mixed landmarks, {} missed merges\n",
            100.0 * t.correct_fraction,
            t.correct,
            a.sightings,
            t.true_landmarks,
            t.false_merges,
            t.mixed_landmarks,
            t.missed_merges
        ));
    }
    s
}

/// `--trajectory` and `--truth-trajectory`.
fn write_trajectories(
    args: &SolveArgs,
    problem: &graphslam::Problem,
    solution: &solve::Solution,
) -> Result<(), String> {
    let write = |out: &Path, poses: &[Option<graphslam::Pose2>], selection| {
        write_trajectory_path(out, problem, poses, selection)
            .map_err(|e| format!("cannot write {}: {e}", out.display()))?;
        note(&format!("wrote {}", out.display()));
        Ok::<(), String>(())
    };
    if let Some(out) = &args.trajectory {
        let kitti = TrajectoryFormat::from_path(out) == Some(TrajectoryFormat::Kitti);
        let selection = if kitti && args.truth_trajectory.is_some() {
            Selection::WithTruth
        } else {
            Selection::All
        };
        let poses: Vec<_> = solution.values.poses.iter().copied().map(Some).collect();
        write(out, &poses, selection)?;
    }
    if let (Some(out), Some(truth)) = (&args.truth_trajectory, &problem.truth) {
        write(out, &truth.poses, Selection::All)?;
    }
    Ok(())
}

/// `--covariances FILE.json|csv`: the file's format.
fn parse_covariances(s: &str) -> Result<PathBuf, String> {
    let path = PathBuf::from(s);
    match TableFormat::from_path(&path) {
        Some(_) => Ok(path),
        None => Err(format!(
            "'{s}': the covariance file must end in .json or .csv"
        )),
    }
}

/// The marginals at the solution, for `--covariances` (written here; an error fails the run) and the
/// figures' ellipses (left out, with a warning, when they cannot be computed). Each factor counts with its
/// final robust weight (1 after --refine).
fn covariances(
    args: &SolveArgs,
    problem: &graphslam::Problem,
    solution: &solve::Solution,
) -> Result<Option<Marginals>, String> {
    if args.covariances.is_none() && args.figures.is_none() {
        return Ok(None);
    }
    // After --refine the last pass weighed every factor 1.
    let weights = solution.weights.as_deref().filter(|_| !args.refine);
    let m = Marginals::all(problem, &solution.values, weights);
    let Some(out) = &args.covariances else {
        if let Err(e) = &m {
            note(&format!("warning: no uncertainty ellipses: {e}"));
        }
        return Ok(m.ok());
    };
    let m = m.map_err(|e| format!("{}: covariances: {e}", args.file.display()))?;
    let format = TableFormat::from_path(out).expect("checked by the parser");
    output::write_file(out, |w| write_marginals(w, problem, &m, format))
        .map_err(|e| format!("cannot write {}: {e}", out.display()))?;
    note(&format!(
        "wrote {} ({} covariances in {:.3} s)",
        out.display(),
        m.entries.len(),
        m.seconds
    ));
    Ok(Some(m))
}

/// The human-readable summary of a solve.
fn table(r: &SolveReport) -> String {
    // Writing to a String cannot fail.
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: {} poses, {} landmarks, {} factors; {}",
        r.dataset, r.poses, r.landmarks, r.factors, r.algorithm
    );
    let _ = writeln!(
        s,
        "{:>5}  {:>16}  {:>12}  {:>12}  {:>10}  {:>8}",
        "iter", "chi2", "step max", "step norm", "λ or Δ", "time s"
    );
    for it in &r.trace {
        let lambda = it
            .lambda
            .or(it.radius)
            .map(|l| format!("{l:.3e}"))
            .unwrap_or_else(|| "-".into());
        let searched = it
            .extrapolated
            .map(|a| format!("  line search ×{a:.2}"))
            .unwrap_or_default();
        let _ = writeln!(
            s,
            "{:>5}  {:>16.6}  {:>12.3e}  {:>12.3e}  {:>10}  {:>8.4}{searched}",
            it.iteration, it.chi2, it.step_max, it.step_norm, lambda, it.seconds
        );
    }
    let _ = writeln!(
        s,
        "stopped: {} after {} iterations",
        r.stop_description, r.iterations
    );
    let _ = writeln!(
        s,
        "chi2 {:.6} -> {:.6} (start: {}, {:.4} s); optimize {:.4} s (symbolic {:.4}, linearize {:.4}, factorize+solve {:.4}); total {:.4} s",
        r.chi2_initial,
        r.chi2_final,
        r.init,
        r.seconds_init,
        r.seconds_optimize,
        r.seconds_symbolic,
        r.seconds_linearize,
        r.seconds_factorize,
        r.seconds_total
    );
    if let Some(o) = &r.outliers {
        robust_lines(&mut s, o, r.reanalyses);
    }
    if let (Some(me), Some(mae), Some(ate)) = (r.mean_error, r.mae, r.ate) {
        truth_lines(&mut s, r, me, mae, ate);
    }
    if let Some(l) = r.landmark_error {
        let _ = writeln!(s, "landmark error (mean) {l:.4} m");
    }
    for b in &r.biases {
        let _ = writeln!(s, "estimated {}: {:.4}", b.name, b.value);
    }
    if let Some(n) = &r.noise_estimate {
        s.push_str(&noise_table(n));
    }
    if let Some(d) = &r.diagnosis {
        s.push_str(&super::diagnose::table(d));
    }
    s
}

/// The table's robust lines: rejected and pruned factors, the second chance for sightings, the audit and
/// `--robust auto`'s starts.
fn robust_lines(s: &mut String, o: &OutlierReport, reanalyses: usize) {
    let _ = writeln!(
        s,
        "robust: {} factors rejected (weight < 0.1), {} down-weighted (weight < 0.9), {} pruned from the \
         system; {} re-analyses",
        o.rejected, o.downweighted, o.pruned, reanalyses
    );
    if !o.reassociated.is_empty() {
        let moves = o.reassociated.iter().filter(|m| !m.restored);
        let tried = moves.clone().count();
        let kept = moves.filter(|m| m.kept).count();
        let restored = o.reassociated.len() - tried;
        let _ = writeln!(
            s,
            "re-associated: {kept} rejected sightings moved to the one landmark that explains them and kept \
             ({tried} tried, {} rejected again and put back); {restored} restored to their own landmark \
             (within the gate once the marginals are counted)",
            tried - kept
        );
    }
    for a in &o.audited {
        let (when, then) = match a.iteration {
            Some(i) => (
                format!(", a warm phase still creeping after {i} iterations"),
                "the start went on without it",
            ),
            None => (String::new(), "solved again without it"),
        };
        let _ = writeln!(
            s,
            "audit (round {}{when}): loop closure {}{} held out: deleted residual {:.3e}, {:.1} times \
             the closures' spread (quantile {:.1}); {then}",
            a.round,
            a.factor,
            a.place
                .as_deref()
                .map(|p| format!(" ({p})"))
                .unwrap_or_default(),
            a.d2,
            a.scaled,
            a.threshold
        );
    }
    for st in &o.starts {
        let _ = writeln!(
            s,
            "robust auto: start {}{}: TLS objective {:.6}, {} iterations, {:.3} s{}",
            st.kernel,
            if st.kept { " (kept)" } else { "" },
            st.tls_objective,
            st.iterations,
            st.seconds,
            match st.given_up {
                Some(GiveUp::Lost) => " (given up: the other had finished lower)",
                Some(GiveUp::SameInliers) => {
                    " (given up: the other had ended first over the same inliers)"
                }
                Some(GiveUp::Stalled) => {
                    " (given up: its TLS schedule stalled above the other's end)"
                }
                None => "",
            }
        );
    }
}

/// The table's lines against ground truth.
fn truth_lines(s: &mut String, r: &SolveReport, me: [f64; 3], mae: [f64; 3], ate: f64) {
    let _ = writeln!(
        s,
        "vs ground truth: mean error [{:.4}, {:.4}, {:.4}], MAE [{:.4}, {:.4}, {:.4}] (m, m, rad), ATE {:.4} m \
         (aligned), position RMSE {:.4} m (raw, in the anchor's frame)",
        me[0],
        me[1],
        me[2],
        mae[0],
        mae[1],
        mae[2],
        ate,
        r.rmse_position.unwrap_or(f64::NAN)
    );
    if let Some(dr) = r.dead_reckoning_ate {
        let _ = writeln!(s, "initial estimate ATE {dr:.4} m");
    }
}

/// The estimated noise scales, one line per group.
pub(super) fn noise_table(n: &NoiseReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "noise estimated (variance components by {}): {} after {} rounds ({} iterations, {:.3} s)",
        match n.grouping {
            Grouping::Component => "component",
            Grouping::Kind => "kind",
        },
        if n.settled { "settled" } else { "NOT settled" },
        n.rounds,
        n.iterations,
        n.seconds
    );
    for st in &n.starts {
        let _ = writeln!(
            s,
            "  start {}{}: -2 ln L_R {:.3}, {} after {} rounds",
            st.start,
            if st.kept { " (kept)" } else { "" },
            st.score,
            if st.settled { "settled" } else { "not settled" },
            st.rounds
        );
    }
    let _ = writeln!(
        s,
        "  {:<22} {:>8} {:>12} {:>12} {:>8} {:>12} {:>9}",
        "factors", "count", "redundancy", "chi2", "chi2/r", "cov. scale", "σ scale"
    );
    for g in &n.groups {
        let name = match (g.component, g.component_name) {
            (_, Some(c)) => format!("{} {c}", g.kind),
            (Some(c), None) => format!("{} [{c}]", g.kind),
            (None, None) => g.kind.to_string(),
        };
        // A group nothing checks (the anchor) keeps its noise: no ratio to show.
        let (ratio, scale, sigma) = if g.estimated {
            (
                format!("{:.3}", g.chi2 / g.redundancy),
                format!("{:.5}", g.scale),
                format!("{:.4}", g.sigma_scale),
            )
        } else {
            ("-".into(), "kept".into(), "1".into())
        };
        let _ = writeln!(
            s,
            "  {:<22} {:>8} {:>12.1} {:>12.2} {:>8} {:>12} {:>9}",
            name, g.factors, g.redundancy, g.chi2, ratio, scale, sigma
        );
    }
    s
}
