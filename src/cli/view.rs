//! `graphslam view FILE [--out page.html]`: solve with the iterates recorded and write the viewer page.

use super::solve::{SolveArgs, at_file, inputs, options, prepare};
use super::{CliResult, note};
use clap::Args;
use graphslam::output;
use graphslam::solve::{self, covariance::Marginals};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Args)]
pub struct ViewArgs {
    /// Write the page here [default: NAME-view.html in the current folder].
    #[arg(long, help_heading = "Output")]
    pub out: Option<PathBuf>,
    /// Solve as `graphslam solve` does, with the same flags.
    #[command(flatten)]
    pub solve: SolveArgs,
}

pub fn run(args: ViewArgs) -> CliResult {
    let super::solve::Prepared {
        problem,
        read: report,
        ..
    } = prepare(&args.solve)?;
    let out = args.out.clone().unwrap_or_else(|| {
        let name = if problem.name.is_empty() {
            "graph"
        } else {
            problem.name.as_str()
        };
        PathBuf::from(format!("{name}-view.html"))
    });
    // Not onto the input, nor into a multi-file data set's folder.
    output::check_target(&out, &inputs(&args.solve.file, &report), args.solve.force)?;
    let mut opts = options(&args.solve, true);
    let (callback, ticker) =
        super::progress::solving(super::progress::wanted(false), opts.max_iterations);
    opts.progress = callback;
    let solution = solve::solve(&problem, &opts).map_err(|e| at_file(&args.solve.file, e));
    ticker.stop();
    let solution = solution?;
    // The ellipses: every marginal at the solution, each factor with its final robust weight.
    let weights = solution.weights.as_deref().filter(|_| !args.solve.refine);
    let marginals = match Marginals::all(&problem, &solution.values, weights) {
        Ok(m) => Some(m),
        Err(e) => {
            note(&format!("warning: no uncertainty ellipses: {e}"));
            None
        }
    };
    let html = graphslam::view::page(&problem, &solution, marginals.as_ref());
    output::write_file(&out, |w| std::io::Write::write_all(w, html.as_bytes()))
        .map_err(|e| format!("cannot write {}: {e}", out.display()))?;
    note(&format!(
        "wrote {} ({} iterates, {} factors drawn, {:.1} MB)",
        out.display(),
        solution.trace.estimates.len(),
        html.matches("\"k\":").count(),
        html.len() as f64 / 1e6
    ));
    Ok(ExitCode::SUCCESS)
}
