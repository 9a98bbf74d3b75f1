//! `graphslam consistency lab1|lab2|lab3 --runs N`.

use super::{CliResult, print_out};
use clap::{Args, ValueEnum};
use graphslam::consistency::{self, ConsistencyReport, NoiseChoice};
use graphslam::sim::World;
use graphslam::solve::Algorithm;
use std::fmt::Write as _;
use std::process::ExitCode;

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum NoiseArg {
    /// The world's default assumed noise (lab3's is too loose).
    Default,
    /// The true noise typed in, with the lab's recommended iteration limit.
    Tuned,
    /// Estimated from the residuals (--estimate-noise).
    Estimated,
}

fn parse_lab(s: &str) -> Result<World, String> {
    World::parse(s).ok_or_else(|| format!("unknown world '{s}' (expected lab1, lab2 or lab3)"))
}

fn parse_runs(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if (1..=10_000).contains(&n) => Ok(n),
        _ => Err(format!(
            "the number of runs must be a whole number in [1, 10000], got '{}'",
            s.trim()
        )),
    }
}

#[derive(Debug, Args)]
pub struct ConsistencyArgs {
    /// The world: lab1, lab2 or lab3.
    #[arg(value_parser = parse_lab)]
    pub world: World,
    /// Monte Carlo runs (seeds SEED, SEED+1, …), in [1, 10000].
    #[arg(long, default_value = "50", value_parser = parse_runs)]
    pub runs: usize,
    /// The first seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The noise the runs assume.
    #[arg(long, value_enum, default_value = "default")]
    pub noise: NoiseArg,
    /// Optimizer of every run [default: the lab's, graphslam].
    #[arg(long, value_enum)]
    pub algorithm: Option<super::solve::AlgorithmArg>,
    /// Iteration limit of every run [default: the lab's].
    #[arg(long)]
    pub max_iterations: Option<usize>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: ConsistencyArgs) -> CliResult {
    let noise = match args.noise {
        NoiseArg::Default => NoiseChoice::Default,
        NoiseArg::Tuned => NoiseChoice::Tuned,
        NoiseArg::Estimated => NoiseChoice::Estimated,
    };
    let report = if args.algorithm.is_none() && args.max_iterations.is_none() {
        consistency::monte_carlo(args.world, noise, args.runs, args.seed)?
    } else {
        let mut label = format!("{noise:?}").to_ascii_lowercase();
        if let Some(a) = args.algorithm {
            label.push_str(&format!(", {}", Algorithm::from(a).name()));
        }
        if let Some(n) = args.max_iterations {
            label.push_str(&format!(", {n} iterations"));
        }
        consistency::monte_carlo_with(args.world.name(), &label, args.runs, args.seed, |seed| {
            let mut c = noise.case(args.world, seed);
            if let Some(a) = args.algorithm {
                c.algorithm = a.into();
            }
            if let Some(n) = args.max_iterations {
                c.max_iterations = n;
            }
            c
        })?
    };
    if args.json {
        print_out(&format!("{}\n", serde_json::to_string(&report)?))?;
    } else {
        print_out(&table(&report))?;
    }
    Ok(ExitCode::SUCCESS)
}

fn table(r: &ConsistencyReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{} (noise: {}): {} runs from seed {}, {} converged, mean position MAE {:.3} m, {:.1} s",
        r.world, r.noise, r.runs, r.first_seed, r.converged, r.position_mae, r.seconds
    );
    let _ = writeln!(
        s,
        "{:<9} {:>4} {:>10} {:>11} {:>12} {:>20} {:>8}  verdict",
        "kind", "d", "variables", "mean NEES", "median NEES", "95 % bounds", "within"
    );
    for k in &r.kinds {
        let _ = writeln!(
            s,
            "{:<9} {:>4} {:>10} {:>11.3} {:>12.3} {:>20} {:>7.0}%  {}",
            k.kind,
            k.dim,
            k.variables,
            k.mean_nees,
            k.median_nees,
            format!("[{:.3}, {:.3}]", k.bounds[0], k.bounds[1]),
            100.0 * k.within,
            k.verdict.name()
        );
    }
    s
}
