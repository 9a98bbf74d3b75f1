//! Gauss-Newton: linearize, solve `Ω δ = ξ`, apply `δ`, repeat.
//!
//! No step control: each step is the minimiser of the local quadratic model, so χ² may rise on a badly
//! nonlinear problem (the lab's third world shows it). Levenberg-Marquardt adds the control.

use super::linear_system::{Cholesky, Layout, LinearSystem, robust_chi2};
use super::{Options, Recorder, Solution, SolveError, StopReason, lap};
use crate::graph::Problem;
use std::time::Instant;

pub fn solve(problem: &Problem, options: &Options) -> Result<Solution, SolveError> {
    let start = Instant::now();
    let mut rec = Recorder::new(options, start);
    let layout = Layout::new(problem, &problem.gauge(), true);
    if layout.n == 0 {
        return Err(SolveError::Empty);
    }
    let mut sys = LinearSystem::new(problem, layout);
    let t = Instant::now();
    let mut chol = Cholesky::new(&sys.omega)?;
    lap(&mut rec.seconds_symbolic, t);

    let mut values = problem.initial.clone();
    let mut chi2 = robust_chi2(problem, &values, &options.robust);
    rec.initial(chi2, &values);
    let mut stop = StopReason::MaxIterations;
    for iteration in 1..=options.max_iterations {
        let t = Instant::now();
        sys.linearize(problem, &values, &options.robust);
        lap(&mut rec.seconds_linearize, t);
        let t = Instant::now();
        chol.factorize(&sys.omega)
            .map_err(|s| sys.singular(problem, s))?;
        let mut delta = sys.xi();
        chol.solve_in_place(&mut delta);
        lap(&mut rec.seconds_factorize, t);
        sys.layout.apply(&mut values, &delta);
        let chi2_new = robust_chi2(problem, &values, &options.robust);
        rec.push(iteration, chi2_new, &delta, None, 0, &values);
        let test = rec.stop_test(chi2, chi2_new, &delta);
        chi2 = chi2_new;
        if let Some(reason) = test {
            stop = reason;
            break;
        }
    }
    Ok(rec.finish(values, stop))
}
