//! Error metrics against ground truth.
//!
//! For every pose `i` that has a truth, the error is `eᵢ = x̂ᵢ − xᵢ` per coordinate, the heading difference
//! normalised to (−π, π]. Over the `N` such poses:
//!
//! ```text
//! mean error   = (1/N) Σ eᵢ                   (per x, y, θ: the bias, as the lab reports it)
//! MAE          = (1/N) Σ |eᵢ|                 (per x, y, θ)
//! RMSE         = √((1/N) Σ (e_x² + e_y²))      (position)
//! ATE          = min over R, t of √((1/N) Σ ‖R p̂ᵢ + t − pᵢ‖²)
//! final drift  = ‖p̂ − p‖ of the last pose with truth
//! ```
//!
//! The ATE (absolute trajectory error) is the position RMSE after the best rigid alignment of the estimate onto
//! the truth: rotation and translation, no scale, as the evo tool computes it with Umeyama's method (Umeyama,
//! *Least-squares estimation of transformation parameters between two point patterns*, IEEE PAMI 1991). In 2D
//! the optimum is closed form: with centred points `p̂'`, `p'`, the rotation angle is
//! `φ = atan2(Σ p̂'ₓp'ᵧ − p̂'ᵧp'ₓ, Σ p̂'ₓp'ₓ + p̂'ᵧp'ᵧ)` and `t = p̄ − R(φ) p̂̄`. It is blind to an error of the
//! whole map's placement (which the anchor, not the data, decides) and so measures the shape; the raw errors
//! measure the placement too.
//!
//! Landmarks get the same treatment with Euclidean distances: mean, RMSE and largest error, and the RMSE after
//! their own best rigid alignment.

use crate::geometry::{Point2, Pose2, normalize_angle};
use crate::graph::{GroundTruth, Values};
use serde::Serialize;

/// Errors of a path against its truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseErrors {
    /// Number of poses compared (those with a truth).
    pub count: usize,
    /// Mean of `estimate − truth` for x, y (m) and θ (rad).
    pub mean_error: [f64; 3],
    /// Mean absolute error for x, y (m) and θ (rad).
    pub mae: [f64; 3],
    /// Mean Euclidean position error (m).
    pub mean_position_error: f64,
    /// Root-mean-square position error (m).
    pub rmse_position: f64,
    /// Absolute trajectory error: position RMSE after the best rigid alignment (m).
    pub ate: f64,
    /// Position error of the last pose that has a truth (m).
    pub final_drift: f64,
}

/// Errors of a map against its truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LandmarkErrors {
    /// Number of landmarks compared.
    pub count: usize,
    /// Mean Euclidean error (m).
    pub mean: f64,
    /// Root-mean-square Euclidean error (m).
    pub rmse: f64,
    /// Largest Euclidean error (m).
    pub max: f64,
    /// RMSE after the best rigid alignment of the map onto the true map (m).
    pub aligned_rmse: f64,
}

/// Both, for one estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Evaluation {
    /// Path errors; `None` when no pose has a truth.
    pub poses: Option<PoseErrors>,
    /// Map errors; `None` when no landmark has a truth.
    pub landmarks: Option<LandmarkErrors>,
}

/// The rigid transform `T` (rotation and translation, no scale) that minimises `Σ ‖T·estᵢ − truthᵢ‖²`, in closed
/// form. `None` for empty or unequal-length inputs.
pub fn align_rigid(est: &[Point2], truth: &[Point2]) -> Option<Pose2> {
    if est.is_empty() || est.len() != truth.len() {
        return None;
    }
    let n = est.len() as f64;
    let centroid = |ps: &[Point2]| {
        let (sx, sy) = ps
            .iter()
            .fold((0.0, 0.0), |(sx, sy), p| (sx + p.x, sy + p.y));
        Point2::new(sx / n, sy / n)
    };
    let (ce, ct) = (centroid(est), centroid(truth));
    let (mut dot, mut cross) = (0.0, 0.0);
    for (a, b) in est.iter().zip(truth) {
        let (a, b) = (a.sub(&ce), b.sub(&ct));
        dot += a.x * b.x + a.y * b.y;
        cross += a.x * b.y - a.y * b.x;
    }
    // For coincident points both sums vanish and atan2(0, 0) = 0: no rotation, which is as good as any.
    let phi = cross.atan2(dot);
    let rotated = Pose2::new(0.0, 0.0, phi).transform_point(&ce);
    Some(Pose2::new(ct.x - rotated.x, ct.y - rotated.y, phi))
}

/// Position RMSE of `est` against `truth` after [`align_rigid`].
fn aligned_rmse(est: &[Point2], truth: &[Point2]) -> f64 {
    let Some(t) = align_rigid(est, truth) else {
        return f64::NAN;
    };
    let s: f64 = est
        .iter()
        .zip(truth)
        .map(|(a, b)| sq(&t.transform_point(a).sub(b)))
        .sum();
    (s / est.len() as f64).sqrt()
}

fn sq(p: &Point2) -> f64 {
    p.x * p.x + p.y * p.y
}

/// Errors of an estimated path against the truth, pose by pose (index `i` of `est` against index `i` of `truth`;
/// entries beyond the shorter slice are ignored). `None` when no pose has a truth.
pub fn pose_errors(est: &[Pose2], truth: &[Option<Pose2>]) -> Option<PoseErrors> {
    let pairs: Vec<(Pose2, Pose2)> = est
        .iter()
        .zip(truth)
        .filter_map(|(e, t)| t.map(|t| (*e, t)))
        .collect();
    let (&(last_e, last_t), n) = (pairs.last()?, pairs.len() as f64);
    let mut sum = [0.0; 3];
    let mut abs = [0.0; 3];
    let mut sq_pos = 0.0;
    let mut dist = 0.0;
    for (e, t) in &pairs {
        let d = [e.x - t.x, e.y - t.y, normalize_angle(e.theta - t.theta)];
        for k in 0..3 {
            sum[k] += d[k];
            abs[k] += d[k].abs();
        }
        sq_pos += d[0] * d[0] + d[1] * d[1];
        dist += d[0].hypot(d[1]);
    }
    let (pe, pt): (Vec<Point2>, Vec<Point2>) = pairs
        .iter()
        .map(|(e, t)| (e.translation(), t.translation()))
        .unzip();
    Some(PoseErrors {
        count: pairs.len(),
        mean_error: sum.map(|s| s / n),
        mae: abs.map(|s| s / n),
        mean_position_error: dist / n,
        rmse_position: (sq_pos / n).sqrt(),
        ate: aligned_rmse(&pe, &pt),
        final_drift: last_e.translation().sub(&last_t.translation()).norm(),
    })
}

/// Mean position error (m) and heading MAE (rad) of each estimate in `iterates` (e.g. a solver's recorded
/// iterates), left out where no pose has a truth.
pub fn iterate_errors(iterates: &[Values], truth: &[Option<Pose2>]) -> (Vec<f64>, Vec<f64>) {
    iterates
        .iter()
        .filter_map(|v| pose_errors(&v.poses, truth))
        .map(|e| (e.mean_position_error, e.mae[2]))
        .unzip()
}

/// Errors of an estimated map against the truth, landmark by landmark (as [`pose_errors`] pairs poses). `None`
/// when no landmark has a truth.
pub fn landmark_error(est: &[Point2], truth: &[Option<Point2>]) -> Option<LandmarkErrors> {
    let (pe, pt): (Vec<Point2>, Vec<Point2>) = est
        .iter()
        .zip(truth)
        .filter_map(|(e, t)| t.map(|t| (*e, t)))
        .unzip();
    if pe.is_empty() {
        return None;
    }
    let n = pe.len() as f64;
    let d: Vec<f64> = pe.iter().zip(&pt).map(|(a, b)| a.sub(b).norm()).collect();
    Some(LandmarkErrors {
        count: pe.len(),
        mean: d.iter().sum::<f64>() / n,
        rmse: (d.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
        max: d.iter().copied().fold(0.0, f64::max),
        aligned_rmse: aligned_rmse(&pe, &pt),
    })
}

/// Path and map errors of `values` against `truth`.
pub fn evaluate(values: &Values, truth: &GroundTruth) -> Evaluation {
    Evaluation {
        poses: pose_errors(&values.poses, &truth.poses),
        landmarks: landmark_error(&values.landmarks, &truth.landmarks),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    fn square() -> Vec<Pose2> {
        vec![
            Pose2::new(0.0, 0.0, 0.0),
            Pose2::new(2.0, 0.0, FRAC_PI_2),
            Pose2::new(2.0, 2.0, PI),
            Pose2::new(0.0, 2.0, -FRAC_PI_2),
        ]
    }

    #[test]
    fn known_offset_gives_known_errors() {
        let truth = square();
        let est: Vec<Pose2> = truth
            .iter()
            .map(|p| Pose2::new(p.x + 0.3, p.y - 0.4, p.theta + 0.1))
            .collect();
        let t: Vec<Option<Pose2>> = truth.into_iter().map(Some).collect();
        let e = pose_errors(&est, &t).unwrap();
        assert_eq!(e.count, 4);
        assert!(
            close(e.mean_error[0], 0.3)
                && close(e.mean_error[1], -0.4)
                && close(e.mean_error[2], 0.1)
        );
        assert!(close(e.mae[0], 0.3) && close(e.mae[1], 0.4) && close(e.mae[2], 0.1));
        // ‖(0.3, −0.4)‖ = 0.5 at every pose.
        assert!(close(e.rmse_position, 0.5) && close(e.final_drift, 0.5));
        // A pure translation aligns away completely.
        assert!(e.ate < 1e-12);
    }

    #[test]
    fn signed_errors_cancel_in_the_mean_not_in_the_mae() {
        let truth = vec![
            Some(Pose2::new(0.0, 0.0, 0.0)),
            Some(Pose2::new(1.0, 0.0, 0.0)),
        ];
        let est = vec![Pose2::new(0.2, 0.0, 0.05), Pose2::new(0.8, 0.0, -0.05)];
        let e = pose_errors(&est, &truth).unwrap();
        assert!(close(e.mean_error[0], 0.0) && close(e.mean_error[2], 0.0));
        assert!(close(e.mae[0], 0.2) && close(e.mae[2], 0.05));
        assert!(close(e.rmse_position, 0.2) && close(e.final_drift, 0.2));
        // Best alignment: the two estimated points are 0.6 apart, the true ones 1.0; centred at the same point
        // with no rotation, each is 0.2 off.
        assert!(close(e.ate, 0.2));
    }

    #[test]
    fn rotated_and_shifted_copy_has_zero_ate_but_raw_error() {
        let truth = square();
        let t = Pose2::new(5.0, -1.0, 0.7);
        let est: Vec<Pose2> = truth.iter().map(|p| t.compose(p)).collect();
        let tr: Vec<Option<Pose2>> = truth.iter().copied().map(Some).collect();
        let e = pose_errors(&est, &tr).unwrap();
        assert!(e.ate < 1e-12, "ate {}", e.ate);
        assert!(close(e.mae[2], 0.7) && close(e.mean_error[2], 0.7));
        // The first pose is at the origin, so its error is the translation itself.
        let first = est[0].translation().sub(&truth[0].translation()).norm();
        assert!(close(first, 5.0_f64.hypot(1.0)));
        assert!(e.rmse_position > 1.0);
        // The alignment found is the inverse of the transform applied.
        let pe: Vec<Point2> = est.iter().map(Pose2::translation).collect();
        let pt: Vec<Point2> = truth.iter().map(Pose2::translation).collect();
        let a = align_rigid(&pe, &pt).unwrap();
        let inv = t.inverse();
        assert!(close(a.x, inv.x) && close(a.y, inv.y) && close(a.theta, inv.theta));
    }

    #[test]
    fn heading_error_wraps() {
        let truth = vec![Some(Pose2::new(0.0, 0.0, PI - 0.1))];
        let est = vec![Pose2::new(0.0, 0.0, -PI + 0.1)];
        let e = pose_errors(&est, &truth).unwrap();
        assert!((e.mean_error[2] - 0.2).abs() < 1e-12 && (e.mae[2] - 0.2).abs() < 1e-12);
    }

    #[test]
    fn unknown_truth_is_skipped() {
        let truth = vec![
            Some(Pose2::new(0.0, 0.0, 0.0)),
            None,
            Some(Pose2::new(1.0, 0.0, 0.0)),
        ];
        let est = vec![
            Pose2::new(0.1, 0.0, 0.0),
            Pose2::new(50.0, 50.0, 1.0),
            Pose2::new(1.3, 0.0, 0.0),
        ];
        let e = pose_errors(&est, &truth).unwrap();
        assert_eq!(e.count, 2);
        assert!(close(e.mae[0], 0.2) && close(e.mean_error[1], 0.0) && close(e.final_drift, 0.3));
        assert!(pose_errors(&est, &[None, None, None]).is_none());
        assert!(pose_errors(&[], &[]).is_none());
    }

    #[test]
    fn landmark_errors_by_hand() {
        let truth = [
            Point2::new(0.0, 0.0),
            Point2::new(4.0, 0.0),
            Point2::new(0.0, 3.0),
        ];
        // Errors of length 0.3, 0.4 and 1.2.
        let est = [
            Point2::new(0.3, 0.0),
            Point2::new(4.0, 0.4),
            Point2::new(0.0, 1.8),
        ];
        let t: Vec<Option<Point2>> = truth.iter().copied().map(Some).collect();
        let e = landmark_error(&est, &t).unwrap();
        assert_eq!(e.count, 3);
        assert!(close(e.mean, (0.3 + 0.4 + 1.2) / 3.0));
        assert!(close(e.rmse, ((0.09 + 0.16 + 1.44) / 3.0_f64).sqrt()));
        assert!(close(e.max, 1.2));
        assert!(e.aligned_rmse < e.rmse);

        // A rigidly moved map: zero aligned error, raw error equal to the (uniform) shift.
        let shift = Pose2::new(1.0, 2.0, 0.0);
        let moved: Vec<Point2> = truth.iter().map(|p| shift.transform_point(p)).collect();
        let e = landmark_error(&moved, &t).unwrap();
        assert!(
            close(e.mean, 5.0_f64.sqrt()) && close(e.max, 5.0_f64.sqrt()) && e.aligned_rmse < 1e-12
        );
        assert!(landmark_error(&est, &[None, None, None]).is_none());
    }

    #[test]
    fn evaluate_combines_both() {
        let gt = GroundTruth {
            poses: vec![Some(Pose2::new(0.0, 0.0, 0.0))],
            landmarks: vec![Some(Point2::new(1.0, 1.0))],
        };
        let v = Values {
            poses: vec![Pose2::new(0.0, 0.5, 0.0)],
            landmarks: vec![Point2::new(1.0, 1.0)],
            ..Values::default()
        };
        let e = evaluate(&v, &gt);
        assert!(close(e.poses.unwrap().mae[1], 0.5));
        assert!(close(e.landmarks.unwrap().max, 0.0));
        let json = serde_json::to_string(&e).unwrap();
        assert!(json.contains("\"mean_error\"") && json.contains("\"aligned_rmse\""));
    }
}
