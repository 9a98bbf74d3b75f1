//! Planar geometry: poses in SE(2), points in R², and the handful of operations GraphSLAM needs.
//!
//! A pose `X = (x, y, θ)` maps a point `p` from its own frame to the world frame: `X·p = R(θ)p + t`.
//! `compose` is the group product `Xa·Xb`, `inverse` its inverse, and `between(a, b) = a⁻¹·b` is the pose of
//! `b` seen from `a` (g2o's and GTSAM's relative measurement). Angles are kept in (−π, π].

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Normalise an angle to (−π, π].
#[inline]
pub fn normalize_angle(a: f64) -> f64 {
    if a > -PI && a <= PI {
        return a;
    }
    let mut r = a.rem_euclid(2.0 * PI); // [0, 2π)
    if r > PI {
        r -= 2.0 * PI;
    }
    r
}

/// A 2D point or landmark position.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point2 {
    /// First coordinate, metres: in the world frame, or in the robot frame where a measurement says so.
    pub x: f64,
    /// Second coordinate, metres, in the same frame as `x`.
    pub y: f64,
}

impl Point2 {
    /// The point `(x, y)`.
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }
    /// Euclidean length `‖p‖`, the distance from the origin.
    pub fn norm(&self) -> f64 {
        self.x.hypot(self.y)
    }
    /// The vector `self − o`.
    pub fn sub(&self, o: &Point2) -> Point2 {
        Point2::new(self.x - o.x, self.y - o.y)
    }
    /// Whether both coordinates are finite (no NaN or ∞).
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }
}

/// A robot pose in the plane: position and heading θ (radians, normalised).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2 {
    /// Position, first coordinate, metres (world frame).
    pub x: f64,
    /// Position, second coordinate, metres (world frame).
    pub y: f64,
    /// Heading, radians in (−π, π], counter-clockwise from the x axis.
    pub theta: f64,
}

impl Pose2 {
    /// The pose `(x, y, θ)`, with `θ` normalised to (−π, π].
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self {
            x,
            y,
            theta: normalize_angle(theta),
        }
    }
    /// The identity `(0, 0, 0)`: the world frame itself.
    pub const fn identity() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            theta: 0.0,
        }
    }
    /// `[x, y, θ]`, g2o's `t2v`.
    pub fn to_vector(&self) -> [f64; 3] {
        [self.x, self.y, self.theta]
    }
    /// g2o's `v2t`.
    pub fn from_vector(v: [f64; 3]) -> Self {
        Self::new(v[0], v[1], v[2])
    }
    /// The position `(x, y)` as a point.
    pub fn translation(&self) -> Point2 {
        Point2::new(self.x, self.y)
    }
    /// Whether all three components are finite (no NaN or ∞).
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.theta.is_finite()
    }
    /// `self · other`.
    pub fn compose(&self, o: &Pose2) -> Pose2 {
        let (s, c) = self.theta.sin_cos();
        Pose2::new(
            self.x + c * o.x - s * o.y,
            self.y + s * o.x + c * o.y,
            self.theta + o.theta,
        )
    }
    /// `self⁻¹`.
    pub fn inverse(&self) -> Pose2 {
        let (s, c) = self.theta.sin_cos();
        Pose2::new(
            -c * self.x - s * self.y,
            s * self.x - c * self.y,
            -self.theta,
        )
    }
    /// `self⁻¹ · other`: `other` expressed in the frame of `self`.
    pub fn between(&self, o: &Pose2) -> Pose2 {
        let (s, c) = self.theta.sin_cos();
        let dx = o.x - self.x;
        let dy = o.y - self.y;
        Pose2::new(c * dx + s * dy, -s * dx + c * dy, o.theta - self.theta)
    }
    /// A point given in this pose's frame, in world coordinates: `R p + t`.
    pub fn transform_point(&self, p: &Point2) -> Point2 {
        let (s, c) = self.theta.sin_cos();
        Point2::new(self.x + c * p.x - s * p.y, self.y + s * p.x + c * p.y)
    }
    /// A world point in this pose's frame: `Rᵀ (p − t)`.
    pub fn inverse_transform_point(&self, p: &Point2) -> Point2 {
        let (s, c) = self.theta.sin_cos();
        let dx = p.x - self.x;
        let dy = p.y - self.y;
        Point2::new(c * dx + s * dy, -s * dx + c * dy)
    }
    /// Apply a state increment `[dx, dy, dθ]` additively (the update used by g2o's `VertexSE2::oplus`
    /// and by the lab's GraphSLAM): position and heading are added, the heading re-normalised.
    pub fn oplus(&self, d: &[f64]) -> Pose2 {
        Pose2::new(self.x + d[0], self.y + d[1], self.theta + d[2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalize_is_in_half_open_interval() {
        assert_eq!(normalize_angle(PI), PI);
        assert!((normalize_angle(-PI) - PI).abs() < 1e-15);
        assert!((normalize_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((normalize_angle(7.0) - (7.0 - 2.0 * PI)).abs() < 1e-12);
        assert!((normalize_angle(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
    }

    #[test]
    fn compose_inverse_between_agree() {
        let a = Pose2::new(1.0, -2.0, 0.7);
        let b = Pose2::new(-3.0, 0.5, -2.9);
        let d = a.between(&b);
        let d2 = a.inverse().compose(&b);
        assert!((d.x - d2.x).abs() < 1e-12 && (d.y - d2.y).abs() < 1e-12);
        assert!(normalize_angle(d.theta - d2.theta).abs() < 1e-12);
        let b2 = a.compose(&d);
        assert!((b2.x - b.x).abs() < 1e-12 && (b2.y - b.y).abs() < 1e-12);
        assert!(normalize_angle(b2.theta - b.theta).abs() < 1e-12);
        let p = Point2::new(0.3, 4.0);
        let q = a.inverse_transform_point(&a.transform_point(&p));
        assert!((q.x - p.x).abs() < 1e-12 && (q.y - p.y).abs() < 1e-12);
    }
}
