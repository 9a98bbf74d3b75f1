//! Subcommands and their flags.

mod lab;
mod solve;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// 2D GraphSLAM: solve pose graphs and landmark maps, run the classic lab on simulated worlds.
#[derive(Debug, Parser)]
#[command(name = "graphslam", version, about, long_about = None, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Optimize a graph file (g2o, TORO, or the lab's format) and report what happened.
    Solve(solve::SolveArgs),
    /// Make a lab world with ground truth and write it to a file.
    Simulate(lab::SimulateArgs),
    /// Run the lab: lab1, lab2, lab3 (default and tuned) and the worlds with GPS, compass, gyro or ranges
    /// added; print the table, write the figures.
    Demo(lab::DemoArgs),
}

pub fn run() -> Result<ExitCode, Box<dyn std::error::Error>> {
    let cli = Cli::parse();
    match cli.command {
        Command::Solve(args) => solve::run(args),
        Command::Simulate(args) => lab::simulate(args),
        Command::Demo(args) => lab::demo(args),
    }
}

/// Parse `a,b,c` into exactly `N` positive numbers.
pub fn parse_sigmas<const N: usize>(s: &str) -> Result<[f64; N], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != N {
        return Err(format!(
            "expected {N} comma-separated standard deviations, got '{s}'"
        ));
    }
    let mut out = [0.0; N];
    for (o, p) in out.iter_mut().zip(parts) {
        *o = p
            .parse::<f64>()
            .map_err(|_| format!("'{p}' is not a number"))?;
        if !(o.is_finite() && *o > 0.0) {
            return Err(format!(
                "standard deviation must be positive and finite, got '{p}'"
            ));
        }
    }
    Ok(out)
}
