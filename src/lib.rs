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
