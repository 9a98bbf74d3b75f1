//! Gauss-Newton: linearize, solve `Ω δ = ξ`, apply `δ`, repeat.
//!
//! No step control: each step is the minimiser of the local quadratic model, so χ² may rise on a badly
//! nonlinear problem (the lab's third world shows it). Levenberg-Marquardt adds the control.

use super::linear_system::Cholesky;
use super::{Options, Solution, SolveError, lap};
use crate::graph::Problem;
use std::time::Instant;

pub fn solve(problem: &Problem, options: &Options) -> Result<Solution, SolveError> {
    let (mut rec, sys) = super::setup(problem, options)?;
    let t = Instant::now();
    let mut chol = Cholesky::new(&sys.omega)?;
    lap(&mut rec.seconds_symbolic, t);
    super::undamped_iterations(problem, options, rec, sys, |sys, xi| {
        chol.factorize(&sys.omega)
            .map_err(|s| sys.singular(problem, s))?;
        let mut delta = xi.to_vec();
        chol.solve_in_place(&mut delta);
        Ok(delta)
    })
}
