//! `graphslam simulate` and `graphslam demo`.

use super::{CliResult, UsageError, in_range, note, parse_number, print_out};
use clap::Args;
use graphslam::geometry::Pose2;
use graphslam::io;
use graphslam::lab::{self, LabReport};
use graphslam::sim::{self, Compass, Gps, Gyro, Ranges, SimOptions, World, manhattan};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

/// What `simulate` makes: a lab world, or a Manhattan pose graph.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SimWorld {
    Lab(World),
    Manhattan,
}

fn parse_world(s: &str) -> Result<SimWorld, String> {
    if s.trim().eq_ignore_ascii_case("manhattan") {
        return Ok(SimWorld::Manhattan);
    }
    World::parse(s)
        .map(SimWorld::Lab)
        .ok_or_else(|| format!("unknown world '{s}' (expected lab1, lab2, lab3 or manhattan)"))
}

fn parse_poses(s: &str) -> Result<usize, String> {
    let n: usize = s
        .trim()
        .parse()
        .map_err(|_| format!("'{}' is not a whole number", s.trim()))?;
    if (2..=manhattan::MAX_POSES).contains(&n) {
        Ok(n)
    } else {
        Err(format!(
            "the number of poses must be in [2, {}], got {n}",
            manhattan::MAX_POSES
        ))
    }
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

/// `A` or `A,B`: one or two finite numbers.
fn parse_one_or_two(s: &str, what: &str) -> Result<(f64, Option<f64>), String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| {
            let x = p
                .trim()
                .parse::<f64>()
                .map_err(|_| format!("'{}' is not a number", p.trim()))?;
            if x.is_finite() {
                Ok(x)
            } else {
                Err(format!("'{}' is not a finite number", p.trim()))
            }
        })
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [a] => Ok((*a, None)),
        [a, b] => Ok((*a, Some(*b))),
        _ => Err(format!("expected {what}, got '{s}'")),
    }
}

/// A pose count: a positive integer given as a number.
fn parse_every(x: f64) -> Result<usize, String> {
    if x >= 1.0 && x.fract() == 0.0 && x <= u32::MAX as f64 {
        Ok(x as usize)
    } else {
        Err(format!(
            "EVERY must be a whole number of poses ≥ 1, got {x}"
        ))
    }
}

fn parse_gps(s: &str) -> Result<Gps, String> {
    let (sigma, every) = parse_one_or_two(s, "SIGMA[,EVERY]")?;
    let g = Gps {
        sigma,
        every: parse_every(every.unwrap_or(1.0))?,
    };
    g.validate().map_err(|e| e.to_string())?;
    Ok(g)
}

fn parse_compass(s: &str) -> Result<Compass, String> {
    let (sigma, every) = parse_one_or_two(s, "SIGMA[,EVERY]")?;
    let c = Compass {
        sigma,
        every: parse_every(every.unwrap_or(1.0))?,
    };
    c.validate().map_err(|e| e.to_string())?;
    Ok(c)
}

fn parse_gyro(s: &str) -> Result<Gyro, String> {
    let (sigma, dt) = parse_one_or_two(s, "SIGMA[,DT]")?;
    let g = Gyro {
        sigma,
        dt: dt.unwrap_or(1.0),
    };
    g.validate().map_err(|e| e.to_string())?;
    Ok(g)
}

/// `SIGMA[,BIAS]`; the bias is estimated unless `--unmodelled-bias` says otherwise (set after parsing).
fn parse_ranges(s: &str) -> Result<Ranges, String> {
    let (sigma, bias) = parse_one_or_two(s, "SIGMA[,BIAS]")?;
    let r = Ranges {
        sigma,
        bias: bias.unwrap_or(0.0),
        estimate_bias: bias.is_some(),
    };
    r.validate().map_err(|e| e.to_string())?;
    Ok(r)
}

fn parse_noise_scale(s: &str) -> Result<f64, String> {
    in_range(parse_number(s)?, &sim::NOISE_SCALE_RANGE, "the noise scale")
}

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// The world: lab1 (small map, simple loop), lab2 (dense map), lab3 (long looping path, sparse map), or
    /// manhattan (an Olson-style grid-walk pose graph of --poses poses, for scale and initialisation tests).
    #[arg(value_parser = parse_world)]
    pub world: SimWorld,
    /// manhattan: the number of poses, in [2, 10⁷] [default: 10000].
    #[arg(long, value_parser = parse_poses)]
    pub poses: Option<usize>,
    /// Seed of the simulated noise (same seed, same file).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Start the initial estimate (dead reckoning) here instead of at the true start: x,y,theta.
    #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
    pub start: Option<Pose2>,
    /// Scale the robot's true noise and the assumed noise by this factor, in [1e-6, 1e6] (not the extra
    /// sensors' σ).
    #[arg(long, default_value = "1", value_parser = parse_noise_scale, allow_hyphen_values = true)]
    pub noise_scale: f64,
    /// Add GPS fixes: position + N(0, SIGMA²) per coordinate (m), at poses 0, EVERY, 2·EVERY, … (default 1).
    #[arg(long, value_name = "SIGMA[,EVERY]", value_parser = parse_gps)]
    pub gps: Option<Gps>,
    /// Add a compass: heading + N(0, SIGMA²) (rad), at poses 0, EVERY, 2·EVERY, … (default 1).
    #[arg(long, value_name = "SIGMA[,EVERY]", value_parser = parse_compass)]
    pub compass: Option<Compass>,
    /// Add a gyro between consecutive poses: the step's true mean turn rate + N(0, SIGMA²) (rad/s), steps of
    /// DT seconds (default 1).
    #[arg(long, value_name = "SIGMA[,DT]", value_parser = parse_gyro)]
    pub gyro: Option<Gyro>,
    /// Add range-only readings to every landmark within the world's sensor range, all around: true range +
    /// BIAS + N(0, SIGMA²) (m). With BIAS, a bias variable is estimated (unless --unmodelled-bias).
    #[arg(long, value_name = "SIGMA[,BIAS]", value_parser = parse_ranges, allow_hyphen_values = true)]
    pub ranges: Option<Ranges>,
    /// With --ranges SIGMA,BIAS: put the offset in the readings but not in the model (no bias variable).
    #[arg(long, requires = "ranges")]
    pub unmodelled_bias: bool,
    /// Write the sightings without landmark ids (GRAPHSLAM_SIGHTING), the true ids in separate
    /// GRAPHSLAM_TRUTH_SIGHTING lines for scoring only: data for `solve --associate`.
    #[arg(long)]
    pub hide_ids: bool,
    /// Output file (the lab's g2o-based format, see docs/FORMAT.md).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn simulate(args: SimulateArgs) -> CliResult {
    let world = match args.world {
        SimWorld::Lab(w) if args.poses.is_none() => w,
        SimWorld::Lab(w) => {
            return Err(Box::new(UsageError(format!(
                "--poses is for manhattan, not {w}"
            ))));
        }
        SimWorld::Manhattan => return simulate_manhattan(&args),
    };
    let mut ranges = args.ranges;
    if let Some(r) = ranges.as_mut()
        && args.unmodelled_bias
    {
        r.estimate_bias = false;
    }
    let opts = SimOptions {
        seed: args.seed,
        start_guess: args.start,
        noise_scale: args.noise_scale,
        gps: args.gps,
        compass: args.compass,
        gyro: args.gyro,
        ranges,
        ..SimOptions::default()
    };
    let problem = sim::simulate(world, &opts)?;
    let noise = sim::assumed_noise(world, &opts);
    if args.hide_ids {
        let (rest, sightings) = graphslam::sighting::hide_ids(&problem)?;
        graphslam::output::write_file(&args.out, |w| {
            io::g2o::write_anonymous(w, &rest, &rest.initial, Some(&noise), &sightings)
        })
        .map_err(|e| format!("cannot write {}: {e}", args.out.display()))?;
        note(&format!(
            "wrote {}: {} poses, {} sightings without landmark ids, {} other factors",
            args.out.display(),
            rest.num_poses(),
            sightings.list.len(),
            rest.factors.len()
        ));
        return Ok(ExitCode::SUCCESS);
    }
    io::write_path_with_noise(&args.out, &problem, &problem.initial, Some(&noise))
        .map_err(|e| format!("cannot write {}: {e}", args.out.display()))?;
    wrote(&args.out, &problem);
    Ok(ExitCode::SUCCESS)
}

/// `simulate manhattan`: the lab's sensor and noise flags do not apply to it.
fn simulate_manhattan(args: &SimulateArgs) -> CliResult {
    let lab_only = [
        (args.start.is_some(), "--start"),
        (args.noise_scale != 1.0, "--noise-scale"),
        (args.gps.is_some(), "--gps"),
        (args.compass.is_some(), "--compass"),
        (args.gyro.is_some(), "--gyro"),
        (args.ranges.is_some(), "--ranges"),
        (args.hide_ids, "--hide-ids"),
    ];
    if let Some((_, flag)) = lab_only.iter().find(|(given, _)| *given) {
        return Err(Box::new(UsageError(format!(
            "{flag} is for the lab worlds, not manhattan"
        ))));
    }
    let opts = manhattan::ManhattanOptions {
        poses: args
            .poses
            .unwrap_or(manhattan::ManhattanOptions::default().poses),
        seed: args.seed,
        ..manhattan::ManhattanOptions::default()
    };
    let problem = manhattan::manhattan(&opts)?;
    io::write_path(&args.out, &problem, &problem.initial)
        .map_err(|e| format!("cannot write {}: {e}", args.out.display()))?;
    wrote(&args.out, &problem);
    Ok(ExitCode::SUCCESS)
}

fn wrote(out: &std::path::Path, problem: &graphslam::graph::Problem) {
    note(&format!(
        "wrote {}: {} poses, {} landmarks, {} factors",
        out.display(),
        problem.num_poses(),
        problem.num_landmarks(),
        problem.factors.len()
    ));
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

pub fn demo(args: DemoArgs) -> CliResult {
    std::fs::create_dir_all(&args.out)
        .map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let rows = lab::run_demo(args.seed, &args.out, args.svg)?;
    if args.json {
        print_out(&format!("{}\n", serde_json::to_string_pretty(&rows)?))?;
        return Ok(ExitCode::SUCCESS);
    }
    let mut s = runs_table(&rows);
    s.push_str(&effects_table(&lab::sensor_effects(&rows)));
    let _ = writeln!(
        s,
        "figures in {}/ (map, error per iteration and pattern of Ω for each run)",
        args.out.display()
    );
    print_out(&s)?;
    Ok(ExitCode::SUCCESS)
}

fn yes_no(b: bool) -> &'static str {
    if b { "yes" } else { "no" }
}

/// One line per run. (Writing to a String cannot fail.)
fn runs_table(rows: &[LabReport]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<23} {:>5} {:>9} {:>26} {:>26} {:>8} {:>26} {:>7}  sensors",
        "dataset",
        "iter",
        "converged",
        "mean error [x, y, θ]",
        "MAE [x, y, θ]",
        "ATE m",
        "dead-reckoning MAE",
        "time s"
    );
    let v3 = |v: Option<[f64; 3]>| {
        let v = v.unwrap_or([f64::NAN; 3]);
        format!("[{:.3}, {:.3}, {:.3}]", v[0], v[1], v[2])
    };
    for r in rows {
        let sensors = if r.sensors.is_empty() {
            "-".to_string()
        } else {
            r.sensors.join(", ")
        };
        let _ = writeln!(
            s,
            "{:<23} {:>5} {:>9} {:>26} {:>26} {:>8.3} {:>26} {:>7.3}  {sensors}",
            r.run.dataset,
            r.run.iterations,
            yes_no(r.run.converged),
            v3(r.run.mean_error),
            v3(r.run.mae),
            r.run.ate.unwrap_or(f64::NAN),
            v3(r.run.dead_reckoning_mae),
            r.seconds,
        );
    }
    s
}

/// Each sensor run against the plain run of its world and seed (empty without sensor runs).
fn effects_table(effects: &[lab::SensorEffect]) -> String {
    let mut s = String::new();
    if effects.is_empty() {
        return s;
    }
    let _ = writeln!(
        s,
        "\nwhat each sensor adds (position MAE = mean of the x and y MAE; against the plain run of the same world and seed):"
    );
    let _ = writeln!(
        s,
        "{:<23} {:<10} {:>23} {:>17} {:>15}  converged",
        "dataset", "vs", "position MAE m", "heading MAE rad", "ATE m"
    );
    for e in effects {
        let biases: String = e
            .biases
            .iter()
            .map(|b| format!("; {} estimated {:.3}", b.name, b.value))
            .collect();
        let [p0, p1] = e.position_mae;
        let _ = writeln!(
            s,
            "{:<23} {:<10} {:>23} {:>17} {:>15}  {} → {}{}",
            e.dataset,
            e.baseline,
            format!("{p0:.3} → {p1:.3} (×{:.2})", e.position_mae_ratio),
            format!("{:.4} → {:.4}", e.heading_mae[0], e.heading_mae[1]),
            format!("{:.3} → {:.3}", e.ate[0], e.ate[1]),
            yes_no(e.converged[0]),
            yes_no(e.converged[1]),
            biases
        );
    }
    s
}
