//! `graphslam view`: the problem and its solve as one self-contained HTML page (no network: the script and
//! the style are inline, the data a JSON object in the page).
//!
//! The page draws poses, landmarks and the factors between them on a canvas with pan and zoom; rejected
//! outliers (robust weight below [`crate::report::REJECTED`]) in red; 95 % covariance ellipses where they
//! were computed; the ground truth and the initial estimate (dead reckoning, for odometry-initialised data)
//! as layers; and a slider over the solver's iterates (the solve must record them:
//! [`crate::solve::Options::record_estimates`]). Hovering a factor shows its kind, its file line and its χ²
//! at the iteration shown.
//!
//! Each factor is drawn as what it links: `odometry` (a relative pose between consecutive poses), `loop`
//! (a relative pose between any other two), `sighting` (a pose and a landmark), or not at all (priors,
//! GPS, compass, gyro: one variable). The page exposes what it drew as `window.graphslamView` and, for a
//! headless browser's DOM dump, as the text of `<pre id="state">`: counts per layer, the iteration shown,
//! its χ², and any script error.

use crate::factors::{Factor, FactorKind, Var};
use crate::graph::Problem;
use crate::solve::Solution;
use crate::solve::covariance::Marginals;
use serde::Serialize;

const TEMPLATE: &str = include_str!("page.html");
const DATA_MARK: &str = "/*GRAPHSLAM_DATA*/null";

/// How a factor is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Link {
    /// A relative pose (between or odometry factor) linking consecutive poses.
    Odometry,
    /// Any other factor between two poses (a loop closure, or a relative pose skipping poses).
    Loop,
    /// A factor linking a pose and a landmark.
    Sighting,
    /// One variable (a prior, GPS, compass, gyro): not drawn.
    Unary,
}

/// What a factor links, for drawing: the kind of line and its two ends (pose or landmark indices).
pub fn link(f: &Factor) -> (Link, Option<(Var, Var)>) {
    let vars: Vec<Var> = f
        .vars()
        .iter()
        .copied()
        .filter(|v| !matches!(v, Var::Bias(_)))
        .collect();
    let pose = vars.iter().find(|v| matches!(v, Var::Pose(_))).copied();
    let landmark = vars.iter().find(|v| matches!(v, Var::Landmark(_))).copied();
    match (vars.as_slice(), pose, landmark) {
        ([Var::Pose(a), Var::Pose(b)], _, _) => {
            let kind = if a.abs_diff(*b) == 1
                && matches!(f.kind(), FactorKind::Between | FactorKind::Odometry)
            {
                Link::Odometry
            } else {
                Link::Loop
            };
            (kind, Some((Var::Pose(*a), Var::Pose(*b))))
        }
        (_, Some(p), Some(l)) => (Link::Sighting, Some((p, l))),
        _ => (Link::Unary, None),
    }
}

#[derive(Serialize)]
struct FactorData {
    /// Link kind: o(dometry), l(oop), s(ighting).
    k: char,
    /// Ends: pose index, then pose or landmark index (`l` tells which for the second).
    a: usize,
    b: usize,
    kind: &'static str,
    line: Option<String>,
    outlier: bool,
}

#[derive(Serialize)]
struct IterationData {
    iteration: usize,
    chi2: f64,
    /// x, y, θ of every pose, flat.
    poses: Vec<f32>,
    landmarks: Vec<f32>,
    /// χ² of each drawn factor (same order as `factors`) at this iterate.
    factor_chi2: Vec<f32>,
}

#[derive(Serialize)]
struct Ellipse {
    /// Centre at the final estimate and the covariance's upper triangle xx, xy, yy.
    x: f64,
    y: f64,
    xx: f64,
    xy: f64,
    yy: f64,
}

#[derive(Serialize)]
struct PageData<'a> {
    name: &'a str,
    poses: usize,
    landmarks: usize,
    algorithm: &'static str,
    converged: bool,
    stop: &'static str,
    factors: Vec<FactorData>,
    iterations: Vec<IterationData>,
    truth_poses: Option<Vec<Option<[f64; 2]>>>,
    truth_landmarks: Option<Vec<Option<[f64; 2]>>>,
    dead_reckoning: Vec<[f64; 2]>,
    ellipses: Vec<Ellipse>,
}

/// The page for `problem` solved as `solution` (with its iterates recorded, else only the start and the
/// end are shown), with `marginals` at the solution when they were computed.
pub fn page(problem: &Problem, solution: &Solution, marginals: Option<&Marginals>) -> String {
    let (factors, drawn) = drawn_factors(problem, solution);
    let xy = |p: &crate::geometry::Pose2| [p.x, p.y];
    let data = PageData {
        name: &problem.name,
        poses: problem.num_poses(),
        landmarks: problem.num_landmarks(),
        algorithm: solution.summary.algorithm.name(),
        converged: solution.summary.converged,
        stop: solution.summary.stop_reason.describe(),
        factors,
        iterations: iterates(problem, solution, &drawn),
        truth_poses: problem
            .truth
            .as_ref()
            .filter(|t| t.has_poses())
            .map(|t| t.poses.iter().map(|p| p.map(|p| xy(&p))).collect()),
        truth_landmarks: problem
            .truth
            .as_ref()
            .filter(|t| t.has_landmarks())
            .map(|t| t.landmarks.iter().map(|p| p.map(|p| [p.x, p.y])).collect()),
        dead_reckoning: problem.initial.poses.iter().map(xy).collect(),
        ellipses: marginals.map_or_else(Vec::new, |m| ellipses(m, solution)),
    };
    // `</` cannot end the script early: JSON allows `<\/`.
    let json = serde_json::to_string(&data)
        .expect("plain data serialise")
        .replace("</", "<\\/");
    let title = html_escape(&problem.name);
    TEMPLATE
        .replace("GRAPHSLAM_TITLE", &title)
        .replace(DATA_MARK, &json)
}

/// The factors the page draws (those linking two variables), and their indices in the problem.
fn drawn_factors(problem: &Problem, solution: &Solution) -> (Vec<FactorData>, Vec<usize>) {
    let weights = solution.weights.as_deref();
    let mut drawn = Vec::new();
    let mut factors = Vec::new();
    for (i, f) in problem.factors.iter().enumerate() {
        let (kind, ends) = link(f);
        let Some((a, b)) = ends else { continue };
        let index = |v: Var| match v {
            Var::Pose(i) | Var::Landmark(i) | Var::Bias(i) => i,
        };
        factors.push(FactorData {
            k: match kind {
                Link::Odometry => 'o',
                Link::Loop => 'l',
                _ => 's',
            },
            a: index(a),
            b: index(b),
            kind: f.kind().name(),
            line: problem.factor_place(i),
            outlier: weights.is_some_and(|w| w[i] < crate::report::REJECTED),
        });
        drawn.push(i);
    }
    (factors, drawn)
}

/// The recorded iterates, or the start and the end when none were recorded, with the drawn factors'
/// χ² at each.
fn iterates(problem: &Problem, solution: &Solution, drawn: &[usize]) -> Vec<IterationData> {
    let mut estimates: Vec<(usize, f64, &crate::graph::Values)> = solution
        .trace
        .estimates
        .iter()
        .zip(&solution.trace.iterations)
        .map(|(v, it)| (it.iteration, it.chi2, v))
        .collect();
    if estimates.is_empty() {
        estimates.push((0, solution.summary.chi2_initial, &problem.initial));
        estimates.push((
            solution.summary.iterations,
            solution.summary.chi2_final,
            &solution.values,
        ));
    }
    estimates
        .into_iter()
        .map(|(iteration, chi2, v)| IterationData {
            iteration,
            chi2,
            poses: v
                .poses
                .iter()
                .flat_map(|p| [p.x as f32, p.y as f32, p.theta as f32])
                .collect(),
            landmarks: v
                .landmarks
                .iter()
                .flat_map(|p| [p.x as f32, p.y as f32])
                .collect(),
            factor_chi2: drawn
                .iter()
                .map(|&i| problem.factors[i].chi2(v) as f32)
                .collect(),
        })
        .collect()
}

/// The position covariances of the free poses and landmarks, centred on their estimates.
fn ellipses(marginals: &Marginals, solution: &Solution) -> Vec<Ellipse> {
    marginals
        .entries
        .iter()
        .filter(|e| !e.held)
        .filter_map(|e| {
            let c = e.covariance;
            let centre = match e.var {
                Var::Pose(i) => {
                    let p = solution.values.poses[i];
                    [p.x, p.y]
                }
                Var::Landmark(j) => {
                    let l = solution.values.landmarks[j];
                    [l.x, l.y]
                }
                Var::Bias(_) => return None,
            };
            Some(Ellipse {
                x: centre[0],
                y: centre[1],
                xx: c[0][0],
                xy: c[0][1],
                yy: c[1][1],
            })
        })
        .collect()
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn page_is_self_contained_and_carries_every_drawn_factor() {
        let problem = crate::sim::simulate(crate::sim::World::Lab1, &Default::default()).unwrap();
        let options = crate::solve::Options {
            record_estimates: true,
            ..Default::default()
        };
        let solution = crate::solve::solve(&problem, &options).unwrap();
        let html = page(&problem, &solution, None);
        assert!(html.starts_with("<!DOCTYPE html>"));
        // No network: no external script, style, image or font.
        for needle in ["src=\"http", "href=\"http", "url(http", "@import", "<link"] {
            assert!(!html.contains(needle), "{needle}");
        }
        let drawn = problem
            .factors
            .iter()
            .filter(|f| link(f).0 != Link::Unary)
            .count();
        assert_eq!(html.matches("\"k\":").count(), drawn);
        assert_eq!(
            html.matches("\"factor_chi2\":").count(),
            solution.summary.iterations + 1
        );
    }
}
