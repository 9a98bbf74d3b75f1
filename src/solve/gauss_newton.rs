//! Gauss-Newton: linearize, solve `Ω δ = ξ`, apply `δ`, repeat.
//!
//! No step control: each step is the minimiser of the local quadratic model, so χ² may rise on a badly
//! nonlinear problem (the lab's third world shows it). Levenberg-Marquardt adds the control. With
//! [`LinearSolver::Schur`](super::LinearSolver) this is Thrun's GraphSLAM ([`super::graphslam`]).

use super::driver::{Linearization, Proposal, StepPolicy, Verdict};
use super::{Damping, SolveError};

/// Take every step computed.
pub struct GaussNewton;

impl StepPolicy for GaussNewton {
    fn prepare(&mut self, _lin: &mut Linearization, _iteration: usize) -> Result<(), SolveError> {
        Ok(())
    }

    fn propose(&mut self, lin: &mut Linearization) -> Result<Proposal, SolveError> {
        lin.factorize_and_solve().map(Proposal::Step)
    }

    fn judge(&mut self, _: &Linearization, _: &[f64], _: f64, _: f64) -> Verdict {
        Verdict::Accept
    }

    fn damping(&self) -> Option<Damping> {
        None
    }

    fn holds_undamped_factorization(&self) -> bool {
        true
    }
}
