//! # graphslam
//!
//! 2D GraphSLAM: estimate a robot's whole path and its landmark map at once, as one sparse nonlinear
//! least-squares problem over a factor graph.
//!
//! Each measurement is a *factor* ([`factors`]): odometry or controls between consecutive poses, a
//! landmark sighted from a pose, a loop closure, a prior. Linearizing every factor at the current estimate
//! gives the information form `(Ω, ξ)` of Thrun's *Probabilistic Robotics* (ch. 11): `Ω = Σ JᵀΩᵢJ` and the
//! gradient `b = Σ JᵀΩᵢe` (we keep `ξ` relative to the estimate, `ξ = −b`). Solving `Ω δ = ξ` and applying
//! `δ` is one Gauss-Newton step; GraphSLAM proper first *reduces* the landmarks away (a Schur complement of
//! their 2×2 blocks), *solves* the pose system and *recovers* the landmarks ([`solve::graphslam`]).
//!
//! Data flows one way, and each layer uses only the ones before it:
//!
//! ```text
//! file / simulator ──► Problem ──► Solver ──► Solution + Trace ──► evaluation ──► report, figures ──► CLI
//!   (io, sim)          (graph)     (solve)                          (eval)         (report, plot)     (main)
//!                                        the lab's runs (lab) use them all; writes go through (output)
//! ```
//!
//! - [`geometry`]: `Pose2`, `Point2`, compose / inverse / between.
//! - [`factors`]: measurement models, one per file, with their math and Jacobian tests.
//! - [`graph`]: the [`graph::Problem`] (variables, factors, initial estimate, ground truth).
//! - [`solve`]: the linear system and the optimizers (Gauss-Newton, Levenberg-Marquardt, GraphSLAM).
//! - [`io`]: readers (g2o with the lab's extension tags, TORO, GTSAM's text format, and the data sets Plaza,
//!   UTIAS MRCLAM and the Freiburg course) and writers (g2o, TORO), all through one builder.
//! - [`init`]: initial values for the variables a file does not give (used by io).
//! - [`sim`]: the lab's simulated worlds and their noise ([`sim::LabNoise`]); Manhattan pose graphs.
//! - [`lab`]: the lab's runs (simulate, solve, evaluate, draw): what `graphslam demo` does; its defaults, its
//!   noise override ([`lab::NoiseOverride`]) and the sensors' effects.
//! - [`eval`]: error metrics against ground truth.
//! - [`report`]: the summary of a run ([`report::SolveReport`]), for `solve` and each `demo` row.
//! - [`plot`] draws the figures; [`plot::run_figures`] the set of one run.
//! - [`view`]: the problem and its solve as one self-contained HTML page (`graphslam view`).
//! - [`output`]: atomic file writes, and the check that an output does not overwrite an input.
//!
//! # Example: read, solve, evaluate
//!
//! A square driven once around, as g2o text: four odometry edges of 1 m then a left turn (the last one closes
//! the loop back to pose 0), a rough initial estimate in the `VERTEX_SE2` lines, and the true poses in the
//! lab's `GRAPHSLAM_TRUTH_SE2` lines. Read it, solve it with the default options (Levenberg-Marquardt over a
//! sparse Cholesky, pose 0 held as the gauge) and compare the estimate with the truth:
//!
//! ```
//! use graphslam::{eval, io, solve};
//! use std::path::Path;
//!
//! let text = "\
//! VERTEX_SE2 0 0.0 0.0 0.0
//! VERTEX_SE2 1 1.2 0.1 1.4
//! VERTEX_SE2 2 0.9 1.3 3.0
//! VERTEX_SE2 3 -0.2 0.8 -1.7
//! EDGE_SE2 0 1 1 0 1.5707963267948966 100 0 0 100 0 400
//! EDGE_SE2 1 2 1 0 1.5707963267948966 100 0 0 100 0 400
//! EDGE_SE2 2 3 1 0 1.5707963267948966 100 0 0 100 0 400
//! EDGE_SE2 3 0 1 0 1.5707963267948966 100 0 0 100 0 400
//! GRAPHSLAM_TRUTH_SE2 0 0 0 0
//! GRAPHSLAM_TRUTH_SE2 1 1 0 1.5707963267948966
//! GRAPHSLAM_TRUTH_SE2 2 1 1 3.141592653589793
//! GRAPHSLAM_TRUTH_SE2 3 0 1 -1.5707963267948966
//! ";
//! let (problem, _report) = io::g2o::parse_str(text, Path::new("square.g2o"), &io::ReadOptions::default())?;
//! assert_eq!((problem.num_poses(), problem.factors.len()), (4, 4));
//!
//! let solution = solve::solve(&problem, &solve::Options::default())?;
//! assert!(solution.summary.converged);
//! // The measurements agree with each other, so the optimum fits them exactly.
//! assert!(solution.summary.chi2_final < 1e-12);
//!
//! let truth = problem.truth.as_ref().expect("the file has GRAPHSLAM_TRUTH_SE2 lines");
//! let errors = eval::evaluate(&solution.values, truth).poses.expect("every pose has a truth");
//! assert_eq!(errors.count, 4);
//! assert!(errors.mae.iter().all(|&e| e < 1e-6), "MAE {:?}", errors.mae);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! The lab's simulated worlds come with their ground truth; [`io::read_path`] reads any supported file the
//! same way as above:
//!
//! ```
//! use graphslam::{eval, sim, solve};
//!
//! let problem = sim::simulate(sim::World::Lab1, &sim::SimOptions::default())?;
//! let solution = solve::solve(&problem, &solve::Options::default())?;
//! let truth = problem.truth.as_ref().expect("a simulated world has ground truth");
//! // The initial estimate is dead reckoning from the noisy odometry.
//! let before = eval::evaluate(&problem.initial, truth).poses.unwrap();
//! let after = eval::evaluate(&solution.values, truth).poses.unwrap();
//! // Seed 1: mean position error 0.91 m → 0.35 m; ATE (after the best rigid alignment) 0.099 m.
//! assert!(after.mean_position_error < 0.5 * before.mean_position_error);
//! assert!(after.ate < 0.15, "ATE {} m", after.ate);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

// Every public item documented; kept at zero by this lint.
#![warn(missing_docs)]
// Small dense block kernels (2×2, 3×3) read best with explicit indices.
#![allow(clippy::needless_range_loop)]

pub mod assoc;
pub mod consistency;
pub mod corrupt;
pub mod diagnose;
pub mod eval;
pub mod factors;
pub mod geometry;
pub mod graph;
pub mod init;
pub mod io;
pub mod lab;
pub mod output;
pub mod plot;
pub mod report;
pub mod sighting;
pub mod sim;
pub mod solve;
pub mod view;

pub use geometry::{Point2, Pose2};
pub use graph::{Problem, Values};
