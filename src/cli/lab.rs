//! `graphslam simulate` and `graphslam demo`.

use clap::Args;
use graphslam::geometry::Pose2;
use graphslam::io;
use graphslam::lab::{self, DemoRow};
use graphslam::sim::{self, SimOptions, World};
use std::path::PathBuf;
use std::process::ExitCode;

fn parse_world(s: &str) -> Result<World, String> {
    World::parse(s).ok_or_else(|| format!("unknown world '{s}' (expected lab1, lab2 or lab3)"))
}

fn parse_pose(s: &str) -> Result<Pose2, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| {
            p.trim()
                .parse::<f64>()
                .map_err(|_| format!("'{p}' is not a number"))
        })
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [x, y, t] if v.iter().all(|a| a.is_finite()) => Ok(Pose2::new(*x, *y, *t)),
        _ => Err(format!("expected x,y,theta, got '{s}'")),
    }
}

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// The world: lab1 (small map, simple loop), lab2 (dense map), lab3 (long looping path, sparse map).
    #[arg(value_parser = parse_world)]
    pub world: World,
    /// Seed of the simulated noise (same seed, same file).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Start the initial estimate (dead reckoning) here instead of at the true start: x,y,theta.
    #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
    pub start: Option<Pose2>,
    /// Scale the robot's true noise and the assumed noise by this factor.
    #[arg(long, default_value_t = 1.0)]
    pub noise_scale: f64,
    /// Output file (the lab's g2o-based format, see docs/FORMAT.md).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn simulate(args: SimulateArgs) -> Result<ExitCode, Box<dyn std::error::Error>> {
    if !(args.noise_scale.is_finite() && args.noise_scale > 0.0) {
        return Err(format!("--noise-scale must be positive, got {}", args.noise_scale).into());
    }
    let opts = SimOptions {
        seed: args.seed,
        start_guess: args.start,
        noise_scale: args.noise_scale,
        ..SimOptions::default()
    };
    let problem = sim::simulate(args.world, &opts);
    io::write_path(&args.out, &problem, &problem.initial)
        .map_err(|e| format!("cannot write {}: {e}", args.out.display()))?;
    eprintln!(
        "wrote {}: {} poses, {} landmarks, {} factors",
        args.out.display(),
        problem.num_poses(),
        problem.num_landmarks(),
        problem.factors.len()
    );
    Ok(ExitCode::SUCCESS)
}

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Folder for the figures.
    #[arg(long, default_value = "graphslam-demo")]
    pub out: PathBuf,
    /// Print a JSON array (one object per run) instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Seed of the simulated worlds.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also write SVG figures.
    #[arg(long)]
    pub svg: bool,
}

pub fn demo(args: DemoArgs) -> Result<ExitCode, Box<dyn std::error::Error>> {
    std::fs::create_dir_all(&args.out)
        .map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let mut rows = Vec::new();
    for case in lab::demo_cases(args.seed) {
        let run = lab::run_case(&case)?;
        let figures = lab::write_figures(&run, &args.out, args.svg)?;
        rows.push(DemoRow::new(&run, figures));
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "{:<15} {:>5} {:>9} {:>26} {:>26} {:>8} {:>26} {:>7}",
        "dataset",
        "iter",
        "converged",
        "mean error [x, y, θ]",
        "MAE [x, y, θ]",
        "ATE m",
        "dead-reckoning MAE",
        "time s"
    );
    let v3 = |v: [f64; 3]| format!("[{:.3}, {:.3}, {:.3}]", v[0], v[1], v[2]);
    for r in &rows {
        println!(
            "{:<15} {:>5} {:>9} {:>26} {:>26} {:>8.3} {:>26} {:>7.3}",
            r.dataset,
            r.iterations,
            if r.converged { "yes" } else { "no" },
            v3(r.mean_error),
            v3(r.mae),
            r.ate,
            v3(r.dead_reckoning_mae),
            r.seconds
        );
    }
    println!(
        "figures in {}/ (map and error per iteration for each run)",
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
