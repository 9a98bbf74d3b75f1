//! TODO
use super::{Options, Solution, SolveError};
use crate::graph::Problem;
pub fn solve(_p: &Problem, _o: &Options) -> Result<Solution, SolveError> { todo!() }
