//! Scripted paths: a track made of straight segments and circular arcs, cut into controls `u = (Δs, Δθ)`.
//!
//! A straight of length `L` becomes `⌈L/step⌉` controls `(L/n, 0)`; an arc of radius `ρ` turning by `φ` becomes
//! `n = ⌈ρ|φ|/step⌉` controls `(ρ|φ|/n, φ/n)`. Under the lab's motion model (drive `Δs`, then turn `Δθ`) that is
//! the arc's inscribed polygon, which is what a differential-drive robot stepping at a fixed rate drives.

use crate::factors::odometry::Control;
use crate::geometry::Pose2;

/// One piece of a track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Segment {
    /// Drive straight for this many metres.
    Straight(f64),
    /// Drive an arc of this radius (m), turning by this angle (rad; positive = left).
    Arc {
        /// Radius of the arc, metres (positive).
        radius: f64,
        /// Heading change over the arc, radians (positive = left).
        angle: f64,
    },
}

/// The controls that drive `segments` with steps of at most `step` metres.
pub fn script(segments: &[Segment], step: f64) -> Vec<Control> {
    let mut out = Vec::new();
    for s in segments {
        match *s {
            Segment::Straight(len) => {
                let n = (len / step).ceil().max(1.0) as usize;
                out.extend(std::iter::repeat_n(
                    Control {
                        ds: len / n as f64,
                        dtheta: 0.0,
                    },
                    n,
                ));
            }
            Segment::Arc { radius, angle } => {
                let len = radius * angle.abs();
                let n = (len / step).ceil().max(1.0) as usize;
                let c = Control {
                    ds: len / n as f64,
                    dtheta: angle / n as f64,
                };
                out.extend(std::iter::repeat_n(c, n));
            }
        }
    }
    out
}

/// The poses that `controls` reach from `start` under the motion model: `x₀ = start`, `xₜ₊₁ = g(uₜ, xₜ)`.
/// This is dead reckoning when the controls are the odometry, and the reference track when they are a script.
pub fn integrate(start: &Pose2, controls: &[Control]) -> Vec<Pose2> {
    let mut poses = Vec::with_capacity(controls.len() + 1);
    poses.push(*start);
    let mut x = *start;
    for u in controls {
        x = u.apply(&x);
        poses.push(x);
    }
    poses
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn full_circle_returns_to_start() {
        let c = script(
            &[Segment::Arc {
                radius: 5.0,
                angle: 2.0 * PI,
            }],
            0.5,
        );
        // 2π·5 = 31.4 m in steps of at most 0.5 m.
        assert_eq!(c.len(), 63);
        let p = integrate(&Pose2::new(1.0, 2.0, 0.3), &c);
        let end = p.last().unwrap();
        assert!((end.x - 1.0).abs() < 1e-9 && (end.y - 2.0).abs() < 1e-9);
        assert!((end.theta - 0.3).abs() < 1e-9);
    }

    #[test]
    fn straight_splits_evenly() {
        let c = script(&[Segment::Straight(2.0)], 0.75);
        assert_eq!(c.len(), 3);
        assert!(
            c.iter()
                .all(|u| (u.ds - 2.0 / 3.0).abs() < 1e-15 && u.dtheta == 0.0)
        );
        let p = integrate(&Pose2::identity(), &c);
        assert!((p[3].x - 2.0).abs() < 1e-12 && p[3].y.abs() < 1e-12);
    }
}
