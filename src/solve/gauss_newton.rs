//! Gauss-Newton: linearize, solve `Ω δ = ξ`, apply `δ`, repeat.
//!
//! No step control: each step is the minimiser of the local quadratic model, so χ² may rise on a badly
//! nonlinear problem (the lab's third world shows it). Levenberg-Marquardt adds the control.

use super::{Options, Solution, SolveError};
use crate::graph::Problem;

pub fn solve(problem: &Problem, options: &Options) -> Result<Solution, SolveError> {
    let (rec, sys, mut chol) = super::setup_full(problem, options)?;
    super::undamped_iterations(problem, options, rec, sys, |sys, xi| {
        chol.factorize(&sys.omega)
            .map_err(|s| sys.singular(problem, s))?;
        let mut delta = xi.to_vec();
        chol.solve_in_place(&mut delta);
        Ok(delta)
    })
}
