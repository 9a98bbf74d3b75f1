//! Subcommands and their flags.

mod consistency;
mod corrupt;
mod diagnose;
mod inspect;
mod lab;
mod progress;
mod solve;
mod view;

use clap::{Parser, Subcommand};
use std::io::Write;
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
    /// Make a lab world (or a Manhattan pose graph) with ground truth and write it to a file.
    Simulate(lab::SimulateArgs),
    /// Add planted outliers to a graph (false loop closures or wrong landmark ids) and record which
    /// factors are false, so a robust solve can be scored.
    Corrupt(corrupt::CorruptArgs),
    /// Run the lab: lab1, lab2, lab3 (default and tuned) and the worlds with GPS, compass, gyro or ranges
    /// added; print the table, write the figures.
    Demo(lab::DemoArgs),
    /// Draw the information matrix Ω as it fills: before and after the first loop closure, at the end, and
    /// the reduced pose system after the landmarks are eliminated.
    Omega(inspect::OmegaArgs),
    /// Draw the problem as a factor graph, a Bayesian network or a Markov random field (DOT, SVG or PNG).
    Graph(inspect::GraphArgs),
    /// Monte Carlo over seeds: the average NEES of poses and landmarks against the truth, with its 95 % χ²
    /// bounds and the verdict (consistent, over-confident, under-confident).
    Consistency(consistency::ConsistencyArgs),
    /// Diagnose a run: χ² per factor kind against its degrees of freedom, the worst factors with their
    /// lines, outliers, weakly constrained variables, the condition of Ω, oscillation, and for a run that
    /// did not converge the likely cause with the fix to try. Takes solve's flags.
    Diagnose(diagnose::DiagnoseArgs),
    /// Solve and write one self-contained HTML page to look at the graph: pan, zoom, layers, an iteration
    /// slider, the factor under the pointer.
    View(view::ViewArgs),
}

pub type CliResult = Result<ExitCode, Box<dyn std::error::Error>>;

pub fn run() -> CliResult {
    let cli = Cli::parse();
    match cli.command {
        Command::Solve(args) => solve::run(args),
        Command::Simulate(args) => lab::simulate(args),
        Command::Demo(args) => lab::demo(args),
        Command::Corrupt(args) => corrupt::run(args),
        Command::Omega(args) => inspect::omega(args),
        Command::Graph(args) => inspect::graph(args),
        Command::Consistency(args) => consistency::run(args),
        Command::Diagnose(args) => diagnose::run(args),
        Command::View(args) => view::run(args),
    }
}

/// Flags that do not go together (exit 2, as clap's own usage errors).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// Standard output could not be written (a closed pipe, a full disk).
#[derive(Debug, thiserror::Error)]
#[error("cannot write to standard output: {0}")]
pub struct StdoutError(pub std::io::Error);

/// Write `text` to stdout and flush it, an error as [`StdoutError`].
pub fn print_out(text: &str) -> Result<(), StdoutError> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(StdoutError)
}

/// A line on stderr (progress, warnings). A failing stderr has nowhere to be reported, so it is ignored.
pub fn note(line: &str) {
    let _ = writeln!(std::io::stderr(), "{line}");
}

/// A value in `range`, or the message clap shows with the flag's name (exit 2).
pub fn in_range(v: f64, range: &std::ops::RangeInclusive<f64>, what: &str) -> Result<f64, String> {
    if range.contains(&v) {
        Ok(v)
    } else {
        Err(format!(
            "{what} must be in [{:e}, {:e}], got {v:?}",
            range.start(),
            range.end()
        ))
    }
}

/// Parse one number (NaN and infinities are refused by the ranges that follow).
pub fn parse_number(s: &str) -> Result<f64, String> {
    s.trim()
        .parse::<f64>()
        .map_err(|_| format!("'{}' is not a number", s.trim()))
}

/// A standard deviation: positive, in [`graphslam::sim::SIGMA_RANGE`].
pub fn parse_sigma(s: &str) -> Result<f64, String> {
    in_range(
        parse_number(s)?,
        &graphslam::sim::SIGMA_RANGE,
        "a standard deviation (positive)",
    )
}

/// Parse `a,b,c` into exactly `N` standard deviations ([`parse_sigma`]).
pub fn parse_sigmas<const N: usize>(s: &str) -> Result<[f64; N], String> {
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != N {
        return Err(format!(
            "expected {N} comma-separated standard deviations, got '{s}'"
        ));
    }
    let mut out = [0.0; N];
    for (o, p) in out.iter_mut().zip(parts) {
        *o = parse_sigma(p)?;
    }
    Ok(out)
}
