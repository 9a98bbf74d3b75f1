//! The anchor against the direction of travel.
//!
//! The data-set readers (Plaza, UTIAS) anchor the map with a prior on pose 0 at the ground truth's first pose,
//! heading included. With range-only or range-bearing factors nothing else holds the map's rotation, so the
//! whole estimate turns with that one heading: if the ground truth's heading does not follow the convention the
//! odometry drives by (the robot moves along its heading), the map comes out turned about pose 0 against the
//! truth. The aligned error (ATE) cannot see that; the raw error can.
//!
//! The check uses the truth alone, step by step, so the odometry's heading drift does not enter. For each
//! step `k → k'` (from pose `k` until the truth has moved [`MIN_STEP`]) over the first `metres` of true path, the truth moved by `d` in the world and the odometry
//! (the dead-reckoned initial estimate) by `o` in the frame of its pose `k`; the heading at `k` that
//! reconciles them is `atan2(d) − atan2(o)`, to be compared with the truth's own heading there:
//!
//! ```text
//! eₖ = atan2(dᵧ, dₓ) − atan2(oᵧ, oₓ) − θₖ        δ = arg Σ ‖dₖ‖ e^{i eₖ}
//! ```
//!
//! `δ` is the length-weighted circular mean (0 for a truth whose heading points where it drives; ±π for one
//! whose heading points backwards), and `√(−2 ln R)` with `R = ‖Σ ‖dₖ‖ e^{i eₖ}‖ / Σ ‖dₖ‖` its circular
//! spread. A step whose odometry moved less than [`MIN_STEP`] is skipped. The anchor's heading should then be the truth's start heading plus `δ`;
//! [`reanchor`] turns the anchor and the initial estimate with it (rigidly about pose 0, so every relative
//! factor keeps its residual).

use crate::factors::Factor;
use crate::geometry::{Point2, Pose2, normalize_angle};
use crate::graph::Problem;

/// True path length the check averages over by default (m).
pub const DEFAULT_METRES: f64 = 20.0;
/// Turn of the anchor above which a reader should re-anchor (and say so), rad (≈ 2.9°).
pub const DEFAULT_TOLERANCE: f64 = 0.05;
/// Largest circular spread of the per-step disagreements for the mean to be trusted, rad (≈ 29°).
pub const MAX_SPREAD: f64 = 0.5;
/// A step is the stretch from one pose until the truth has moved this far (m): shorter ones give no
/// direction (GPS jitter, a robot turning on the spot). One whose odometry moved less is skipped.
pub const MIN_STEP: f64 = 0.25;

/// What the check found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnchorCheck {
    /// Heading of the anchor: the prior on pose 0 (or its initial value without a prior), rad.
    pub anchor_heading: f64,
    /// Heading of the true pose 0, rad.
    pub truth_heading: f64,
    /// `δ`: the truth's heading against its direction of travel as the odometry drives it, rad.
    pub disagreement: f64,
    /// Circular spread of the per-step disagreements, rad.
    pub spread: f64,
    /// Steps used, and the last pose they reach.
    pub steps: usize,
    /// The last pose the steps reach (an index into the poses).
    pub pose: usize,
    /// True path length they cover (m).
    pub metres: f64,
}

impl AnchorCheck {
    /// The anchor heading that makes the odometry travel where the truth does: the true start heading + `δ`.
    pub fn corrected_heading(&self) -> f64 {
        normalize_angle(self.truth_heading + self.disagreement)
    }
    /// How far to turn the anchor to reach [`AnchorCheck::corrected_heading`].
    pub fn turn(&self) -> f64 {
        normalize_angle(self.corrected_heading() - self.anchor_heading)
    }
    /// Whether the anchor should turn: by more than `tolerance` (rad), with a spread the mean can be trusted at.
    pub fn disagrees(&self, tolerance: f64) -> bool {
        self.turn().abs() > tolerance && self.spread <= MAX_SPREAD
    }
    /// One line for a reader's notes.
    pub fn describe(&self) -> String {
        format!(
            "the ground truth's heading disagrees by {:+.4} rad (spread {:.3}) with its direction of travel over \
             the first {:.1} m as the odometry drives it",
            self.disagreement, self.spread, self.metres
        )
    }
}

/// The anchor's heading: the prior on pose 0 when there is one, else the initial estimate of pose 0.
fn anchor(problem: &Problem) -> Option<Pose2> {
    let prior = problem.factors.iter().find_map(|f| match f {
        Factor::PosePrior(p) if p.pose == 0 => Some(p.measurement),
        _ => None,
    });
    prior.or_else(|| problem.initial.poses.first().copied())
}

/// Compare the anchor with the truth's direction of travel over the first `metres` of true path length.
/// `None` when pose 0 has no truth or the truth never moves.
pub fn check(problem: &Problem, metres: f64) -> Option<AnchorCheck> {
    let truth = problem.truth.as_ref()?;
    let start = (*truth.poses.first()?)?;
    let anchor = anchor(problem)?;
    let dr = &problem.initial.poses;
    let (mut s, mut c, mut length, mut steps, mut last) = (0.0, 0.0, 0.0, 0, 0);
    let mut from: Option<usize> = None;
    for k in 0..dr.len().min(truth.poses.len()) {
        let Some(b) = truth.poses[k] else { continue };
        let Some(a) = from.and_then(|i| truth.poses[i]) else {
            from = Some(k);
            continue;
        };
        let i = from.unwrap_or(k);
        let d = b.translation().sub(&a.translation());
        if d.norm() < MIN_STEP {
            continue;
        }
        from = Some(k);
        let odo = dr[i].between(&dr[k]).translation();
        if odo.norm() < MIN_STEP {
            continue;
        }
        // The heading this step implies: where the truth went, less where the odometry went in the robot frame.
        let heading = d.y.atan2(d.x) - odo.y.atan2(odo.x);
        let e = normalize_angle(heading - a.theta);
        let w = d.norm();
        (s, c, length, steps, last) = (s + w * e.sin(), c + w * e.cos(), length + w, steps + 1, k);
        if length >= metres {
            break;
        }
    }
    if steps == 0 {
        return None;
    }
    let r = (s * s + c * c).sqrt() / length;
    Some(AnchorCheck {
        anchor_heading: anchor.theta,
        truth_heading: start.theta,
        disagreement: s.atan2(c),
        spread: (-2.0 * r.clamp(1e-300, 1.0).ln()).sqrt(),
        steps,
        pose: last,
        metres: length,
    })
}

/// Turn the anchor by `angle` about pose 0's position: the prior on pose 0 and the whole initial estimate
/// (poses and landmarks, rigidly, so every relative factor keeps its residual). Other priors are left alone.
pub fn reanchor(problem: &mut Problem, angle: f64) {
    let Some(centre) = problem.initial.poses.first().map(Pose2::translation) else {
        return;
    };
    let turn = |p: &Point2| {
        let (s, c) = angle.sin_cos();
        let d = p.sub(&centre);
        Point2::new(centre.x + c * d.x - s * d.y, centre.y + s * d.x + c * d.y)
    };
    for p in &mut problem.initial.poses {
        let q = turn(&p.translation());
        *p = Pose2::new(q.x, q.y, p.theta + angle);
    }
    for l in &mut problem.initial.landmarks {
        *l = turn(l);
    }
    for f in &mut problem.factors {
        if let Factor::PosePrior(p) = f
            && p.pose == 0
        {
            let m = p.measurement;
            let q = turn(&m.translation());
            p.measurement = Pose2::new(q.x, q.y, m.theta + angle);
        }
    }
}

/// What a reader does with the check: when the anchor disagrees with the truth's direction of travel by more
/// than `tolerance`, re-anchor at the corrected heading and return the note to report; else `None`.
pub fn reanchor_if_turned(problem: &mut Problem, metres: f64, tolerance: f64) -> Option<String> {
    let c = check(problem, metres)?;
    if !c.disagrees(tolerance) {
        return None;
    }
    reanchor(problem, c.turn());
    Some(format!(
        "{}: anchored at heading {:.4} rad instead",
        c.describe(),
        c.corrected_heading()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{BetweenFactor, Information, PosePriorFactor};
    use crate::graph::GroundTruth;
    use std::f64::consts::PI;

    /// A robot driving 1 m steps along a gentle left curve from `(2, 3)` at heading 0.3, odometry exact. Its
    /// ground truth has the true positions but headings `offset` off the true ones (a heading convention
    /// that disagrees); the anchor and dead reckoning start from the truth's first row, as the readers do.
    fn drive(offset: f64) -> Problem {
        let step = Pose2::new(1.0, 0.0, 0.02);
        let mut path = vec![Pose2::new(2.0, 3.0, 0.3)];
        for k in 0..30 {
            path.push(path[k].compose(&step));
        }
        let truth: Vec<Pose2> = path
            .iter()
            .map(|p| Pose2::new(p.x, p.y, p.theta + offset))
            .collect();
        let mut dr = vec![truth[0]];
        for k in 0..30 {
            dr.push(dr[k].compose(&step));
        }
        let info = Information::from_sigmas(&[0.1, 0.1, 0.01]).unwrap();
        let mut factors = vec![Factor::PosePrior(PosePriorFactor {
            pose: 0,
            measurement: truth[0],
            information: info,
        })];
        factors.extend((0..30).map(|k| Factor::Between(BetweenFactor::new(k, k + 1, step, info))));
        let mut p = Problem {
            factors,
            truth: Some(GroundTruth {
                poses: truth.iter().map(|&t| Some(t)).collect(),
                landmarks: vec![],
            }),
            ..Problem::default()
        };
        p.pose_ids = (0..31).collect();
        p.fixed = vec![false; 31];
        p.initial.poses = dr;
        p.initial.landmarks = vec![Point2::new(5.0, 5.0)];
        p
    }

    #[test]
    fn agreeing_truth_gives_no_disagreement() {
        let p = drive(0.0);
        let c = check(&p, DEFAULT_METRES).unwrap();
        assert!(c.disagreement.abs() < 1e-9 && c.spread < 1e-6, "{c:?}");
        assert!(!c.disagrees(DEFAULT_TOLERANCE));
        assert_eq!((c.steps, c.pose), (20, 20));
        assert!((c.metres - 20.0).abs() < 1e-9, "{c:?}");
        let mut q = p.clone();
        assert_eq!(
            reanchor_if_turned(&mut q, DEFAULT_METRES, DEFAULT_TOLERANCE),
            None
        );
        assert_eq!(q.initial, p.initial);
    }

    #[test]
    fn a_turned_heading_convention_is_measured_and_corrected() {
        for offset in [0.1, -0.13, 2.97, PI - 0.01] {
            let mut p = drive(offset);
            let c = check(&p, DEFAULT_METRES).unwrap();
            assert!((c.disagreement + offset).abs() < 1e-9, "{offset}: {c:?}");
            assert!(
                (c.corrected_heading() - 0.3).abs() < 1e-9,
                "{offset}: {c:?}"
            );
            let note = reanchor_if_turned(&mut p, DEFAULT_METRES, DEFAULT_TOLERANCE).unwrap();
            assert!(note.contains("anchored at heading 0.3000"), "{note}");
            // Dead reckoning now lies on the true positions, and the anchor heads where the robot drives.
            let truth = p.truth.as_ref().unwrap();
            for (e, t) in p.initial.poses.iter().zip(&truth.poses) {
                assert!(e.translation().sub(&t.unwrap().translation()).norm() < 1e-9);
            }
            let Factor::PosePrior(prior) = &p.factors[0] else {
                panic!("prior moved")
            };
            assert!((prior.measurement.theta - 0.3).abs() < 1e-9);
            // A second check finds nothing left to turn.
            assert!(check(&p, DEFAULT_METRES).unwrap().turn().abs() < 1e-9);
            assert_eq!(
                reanchor_if_turned(&mut p, DEFAULT_METRES, DEFAULT_TOLERANCE),
                None
            );
        }
    }

    #[test]
    fn odometry_heading_drift_does_not_count_as_disagreement() {
        // The odometry turns 0.01 rad a step more than the truth: dead reckoning curls away, but each
        // step's direction in the robot frame is still straight ahead.
        let mut p = drive(0.0);
        let step = Pose2::new(1.0, 0.0, 0.03);
        for k in 0..30 {
            p.initial.poses[k + 1] = p.initial.poses[k].compose(&step);
        }
        let c = check(&p, DEFAULT_METRES).unwrap();
        assert!(c.disagreement.abs() < 1e-9, "{c:?}");
    }

    #[test]
    fn scattered_disagreements_are_not_trusted() {
        let mut p = drive(0.0);
        let truth = p.truth.as_mut().unwrap();
        for (k, t) in truth.poses.iter_mut().enumerate() {
            let t = t.as_mut().unwrap();
            t.theta = normalize_angle(t.theta + if k % 2 == 0 { 1.2 } else { -1.0 });
        }
        let c = check(&p, DEFAULT_METRES).unwrap();
        assert!(c.spread > MAX_SPREAD, "{c:?}");
        assert!(!c.disagrees(DEFAULT_TOLERANCE));
    }

    #[test]
    fn reanchor_keeps_relative_residuals_and_turns_landmarks_about_pose_0() {
        let mut p = drive(0.4);
        let chi2_between = |p: &Problem| {
            p.factors
                .iter()
                .skip(1)
                .map(|f| f.chi2(&p.initial))
                .sum::<f64>()
        };
        let before = chi2_between(&p);
        reanchor(&mut p, PI / 2.0);
        assert!((chi2_between(&p) - before).abs() < 1e-9);
        // The landmark at (5, 5) turns a quarter about (2, 3): offset (3, 2) becomes (−2, 3).
        let l = p.initial.landmarks[0];
        assert!(
            (l.x - 0.0).abs() < 1e-9 && (l.y - 6.0).abs() < 1e-9,
            "{l:?}"
        );
    }

    #[test]
    fn no_truth_or_no_motion_gives_none() {
        let mut p = drive(0.0);
        let still = p.initial.poses[0];
        let mut q = p.clone();
        q.initial.poses.iter_mut().for_each(|x| *x = still);
        assert_eq!(check(&q, 1.0), None);
        p.truth.as_mut().unwrap().poses[0] = None;
        assert_eq!(check(&p, 1.0), None);
        p.truth = None;
        assert_eq!(check(&p, 1.0), None);
    }
}
