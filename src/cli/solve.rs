//! `graphslam solve FILE`.

use super::parse_sigmas;
use clap::{Args, ValueEnum};
use graphslam::graph::LabNoise;
use graphslam::io::{self, Format, RangeBias, ReadOptions};
use graphslam::report::SolveReport;
use graphslam::solve::{
    self, Algorithm, LinearSolver, LmDamping, LmOptions, Options, RobustConfig,
};
use std::path::PathBuf;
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
    /// Range-only data (Plaza): estimate a range offset: none, shared (one for the sensor) or per-beacon.
    #[arg(long, default_value = "none", value_parser = parse_range_bias, help_heading = "Real data sets")]
    pub range_bias: RangeBias,
    /// Odometry noise σx,σy,σθ of one step (Plaza, Freiburg) or of one second (UTIAS) [default: the reader's].
    #[arg(long, value_parser = parse_sigmas::<3>, help_heading = "Real data sets")]
    pub odometry_noise: Option<[f64; 3]>,
    /// Range noise σ (m) of range-only or range-bearing readings [default: the reader's].
    #[arg(long, value_parser = parse_positive, help_heading = "Real data sets")]
    pub range_sigma: Option<f64>,
    /// Bearing noise σ (rad) of range-bearing readings [default: the reader's].
    #[arg(long, value_parser = parse_positive, help_heading = "Real data sets")]
    pub bearing_sigma: Option<f64>,
    /// Plaza: a known range scale (calibration); each range z is used as z / SCALE.
    #[arg(long, value_parser = parse_positive, help_heading = "Real data sets")]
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
    /// Iteration limit [default: 100; 20 for graphslam, as in the lab].
    #[arg(long, help_heading = "Solver")]
    pub max_iterations: Option<usize>,
    /// The lab's convergence test: stop when no coordinate changes by more than this (m, rad)
    /// [default for graphslam: 1e-4; otherwise the relative-decrease and step tests apply].
    #[arg(long, value_parser = parse_positive, help_heading = "Solver")]
    pub tolerance: Option<f64>,
    /// Stop when χ² decreases by less than this fraction in an iteration.
    #[arg(long, default_value_t = 1e-6, value_parser = parse_positive, help_heading = "Solver")]
    pub relative_decrease: f64,
    /// Levenberg-Marquardt damping: marquardt (λ·diag Ω, scale-free) or identity (λI, as g2o).
    #[arg(long, value_enum, default_value = "marquardt", help_heading = "Solver")]
    pub lm_damping: DampingArg,
    /// Robust kernel per factor kind, KIND:KERNEL[:PARAM], repeatable: e.g. all:huber:1.345,
    /// point:cauchy:1. Kinds: all, between, point, pose-prior, landmark-prior, odometry, range-bearing,
    /// gps, compass, gyro, range, bearing. Kernels: none, huber, cauchy, tukey (parameter: threshold on the
    /// whitened error √(eᵀΩe)).
    #[arg(long, value_parser = RobustConfig::parse_rule, help_heading = "Solver")]
    pub robust: Vec<(
        Option<graphslam::factors::FactorKind>,
        graphslam::factors::RobustKernel,
    )>,
    /// With --robust: then solve again without kernels from the robust estimate (reports the plain χ²).
    #[arg(long, help_heading = "Solver")]
    pub refine: bool,
    /// Override the motion noise R of control factors: σx,σy,σθ (m, m, rad).
    #[arg(long, value_parser = parse_sigmas::<3>, help_heading = "Noise (lab files)")]
    pub motion_noise: Option<[f64; 3]>,
    /// Override the measurement noise Q of range-bearing sightings: σr,σb (m, rad).
    #[arg(long, value_parser = parse_sigmas::<2>, help_heading = "Noise (lab files)")]
    pub measurement_noise: Option<[f64; 2]>,
    /// Write the solved graph here (format by extension: .graph is TORO, otherwise g2o).
    #[arg(long, short, help_heading = "Output")]
    pub output: Option<PathBuf>,
    /// Write figures here: the map, χ² (and error, with ground truth) per iteration, the pattern of Ω.
    #[arg(long, help_heading = "Output")]
    pub figures: Option<PathBuf>,
    /// Print one JSON object on stdout instead of the table.
    #[arg(long, help_heading = "Output")]
    pub json: bool,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum LinearSolverArg {
    Cholesky,
    Schur,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum DampingArg {
    Marquardt,
    Identity,
}

fn parse_positive(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("expected a positive number, got '{s}'")),
    }
}

fn parse_format(s: &str) -> Result<Format, String> {
    Format::parse(s).ok_or_else(|| {
        format!("unknown format '{s}' (expected auto, g2o, toro, gtsam, plaza, utias or freiburg)")
    })
}

fn parse_range_bias(s: &str) -> Result<RangeBias, String> {
    RangeBias::parse(s)
        .ok_or_else(|| format!("unknown range bias '{s}' (expected none, shared or per-beacon)"))
}

pub fn run(args: SolveArgs) -> Result<ExitCode, Box<dyn std::error::Error>> {
    let t0 = Instant::now();
    let read_opts = ReadOptions {
        skip_unknown: args.skip_unknown,
        range_bias: args.range_bias,
        odometry_sigmas: args.odometry_noise,
        range_sigma: args.range_sigma,
        bearing_sigma: args.bearing_sigma,
        range_scale: args.range_scale,
        estimate_range_scale: args.estimate_range_scale,
    };
    let (mut problem, read_report) =
        io::read_path_with_report(&args.file, args.format, &read_opts)?;
    for w in read_report.warnings() {
        eprintln!("warning: {}: {w}", args.file.display());
    }
    if args.motion_noise.is_some() || args.measurement_noise.is_some() {
        let base = problem.lab_noise.unwrap_or(LabNoise {
            motion: [0.1, 0.1, 0.05],
            measurement: [0.1, 0.05],
        });
        let noise = LabNoise {
            motion: args.motion_noise.unwrap_or(base.motion),
            measurement: args.measurement_noise.unwrap_or(base.measurement),
        };
        problem.set_lab_noise(noise)?;
    }
    let defaults = Options::for_algorithm(args.algorithm.into());
    let options = Options {
        linear_solver: match args.linear_solver {
            Some(LinearSolverArg::Cholesky) => LinearSolver::Cholesky,
            Some(LinearSolverArg::Schur) => LinearSolver::Schur,
            None => defaults.linear_solver,
        },
        max_iterations: args.max_iterations.unwrap_or(defaults.max_iterations),
        state_tolerance: args.tolerance.or(defaults.state_tolerance),
        relative_decrease: args.relative_decrease,
        record_estimates: args.figures.is_some() && problem.truth.is_some(),
        refine: args.refine,
        lm: LmOptions {
            damping: match args.lm_damping {
                DampingArg::Marquardt => LmDamping::Marquardt,
                DampingArg::Identity => LmDamping::Identity,
            },
            ..defaults.lm.clone()
        },
        robust: RobustConfig {
            rules: args.robust.clone(),
        },
        ..defaults
    };
    let solution = solve::solve(&problem, &options)?;
    if let Some(out) = &args.output {
        io::write_path(out, &problem, &solution.values)
            .map_err(|e| format!("cannot write {}: {e}", out.display()))?;
    }
    if let Some(dir) = &args.figures {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        for f in graphslam::report::write_figures(&problem, &solution, dir)? {
            eprintln!("wrote {}", f.display());
        }
    }
    let report = SolveReport::new(&problem, &solution, t0.elapsed().as_secs_f64());
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_table(&report);
    }
    Ok(ExitCode::SUCCESS)
}

fn print_table(r: &SolveReport) {
    println!(
        "{}: {} poses, {} landmarks, {} factors; {}",
        r.dataset, r.poses, r.landmarks, r.factors, r.algorithm
    );
    println!(
        "{:>5}  {:>16}  {:>12}  {:>12}  {:>10}  {:>8}",
        "iter", "chi2", "step max", "step norm", "λ or Δ", "time s"
    );
    for it in &r.trace {
        let lambda = it
            .lambda
            .or(it.radius)
            .map(|l| format!("{l:.3e}"))
            .unwrap_or_else(|| "-".into());
        println!(
            "{:>5}  {:>16.6}  {:>12.3e}  {:>12.3e}  {:>10}  {:>8.4}",
            it.iteration, it.chi2, it.step_max, it.step_norm, lambda, it.seconds
        );
    }
    println!(
        "stopped: {} after {} iterations",
        r.stop_description, r.iterations
    );
    println!(
        "chi2 {:.6} -> {:.6}; optimize {:.4} s (symbolic {:.4}, linearize {:.4}, factorize+solve {:.4}); total {:.4} s",
        r.chi2_initial,
        r.chi2_final,
        r.seconds_optimize,
        r.seconds_symbolic,
        r.seconds_linearize,
        r.seconds_factorize,
        r.seconds_total
    );
    if let (Some(me), Some(mae), Some(ate)) = (r.mean_error, r.mae, r.ate) {
        println!(
            "vs ground truth: mean error [{:.4}, {:.4}, {:.4}], MAE [{:.4}, {:.4}, {:.4}] (m, m, rad), ATE {:.4} m",
            me[0], me[1], me[2], mae[0], mae[1], mae[2], ate
        );
        if let Some(dr) = r.dead_reckoning_ate {
            println!("initial estimate ATE {dr:.4} m");
        }
    }
    if let Some(l) = r.landmark_error {
        println!("landmark error (mean) {l:.4} m");
    }
    for b in &r.biases {
        println!("estimated {}: {:.4}", b.name, b.value);
    }
}
