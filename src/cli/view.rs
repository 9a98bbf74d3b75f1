//! `graphslam view FILE [--out page.html]`: solve with the iterates recorded and write the viewer page.

use super::solve::{SolveArgs, Solved, inputs, options, prepare, solve_step};
use super::{CliResult, UsageError, note};
use clap::Args;
use graphslam::output;
use graphslam::solve::covariance::Marginals;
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

/// Solve's output flags that the page does not honour: refused rather than silently ignored.
fn refuse_output_flags(a: &SolveArgs) -> Result<(), UsageError> {
    let given = [
        ("--output", a.output.is_some()),
        ("--figures", a.figures.is_some()),
        ("--covariances", a.covariances.is_some()),
        ("--trajectory", a.trajectory.is_some()),
        ("--truth-trajectory", a.truth_trajectory.is_some()),
        ("--json", a.json),
        ("--diagnose", a.diagnose),
    ];
    match given.iter().find(|(_, on)| *on) {
        Some((flag, _)) => Err(UsageError(format!(
            "view writes the page only (--out); {flag} is graphslam solve's"
        ))),
        None => Ok(()),
    }
}

pub fn run(args: ViewArgs) -> CliResult {
    refuse_output_flags(&args.solve)?;
    let super::solve::Prepared {
        problem,
        read: report,
        noise,
        association,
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
    // The same solve step as `graphslam solve`: association, noise estimate, second chance.
    let solved = solve_step(&args.solve, problem, noise, association, &opts);
    ticker.stop();
    let Solved {
        problem, solution, ..
    } = solved?;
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
