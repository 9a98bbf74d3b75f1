//! Bearing only, to a landmark (camera, direction finder): g2o's `EDGE_BEARING_SE2_XY`.
//!
//! With `δ = m − t` and `q = δᵀδ`:
//!
//! ```text
//! z = atan2(δy, δx) − θ + η      e = norm(atan2(δy, δx) − θ − z)
//! ∂e/∂t = (δy, −δx)/q   ∂e/∂θ = −1   ∂e/∂m = (−δy, δx)/q
//! ```
//!
//! A landmark needs bearings from two or more poses with distinct lines of sight (triangulation).

use super::model::{FieldError, layout};
use super::{G2oLayout, Information, Linearized, Model, Var, VarKind, VarList, LandmarkHint};
use crate::geometry::normalize_angle;
use crate::graph::Values;

/// A bearing from a pose to a landmark; residual and Jacobians in the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct BearingFactor {
    /// Index of the observing pose in [`Values::poses`].
    pub pose: usize,
    /// Index of the sighted landmark in [`Values::landmarks`].
    pub landmark: usize,
    /// Bearing in the robot frame, radians.
    pub bearing: f64,
    /// Information of the bearing, 1×1 (rad⁻²).
    pub information: Information,
}

impl Model for BearingFactor {
    const NAME: &'static str = "bearing";
    const G2O: &'static [G2oLayout] = &[layout(
            "EDGE_BEARING_SE2_XY",
            &["pose", "landmark", "bearing", "I11"],
            &[VarKind::Pose, VarKind::Landmark],
            1,
        )];

    fn vars(&self) -> VarList {
        VarList::new(&[Var::Pose(self.pose), Var::Landmark(self.landmark)])
    }
    fn set_vars(&mut self, vars: &[usize]) {
        self.pose = vars[0];
        self.landmark = vars[1];
    }
    fn from_g2o(
        _layout: usize,
        vars: &[usize],
        nums: &[f64],
        information: Information,
    ) -> Result<Self, FieldError> {
        Ok(Self {
            pose: vars[0],
            landmark: vars[1],
            bearing: nums[0],
            information,
        })
    }
    fn to_g2o(&self, nums: &mut Vec<f64>) -> usize {
        nums.push(self.bearing);
        0
    }
    fn landmark_hint(&self, v: &Values) -> Option<(usize, LandmarkHint)> {
        let x = &v.poses[self.pose];
        let line = LandmarkHint::Line {
            origin: x.translation(),
            angle: x.theta + self.bearing,
        };
        Some((self.landmark, line))
    }

    fn residual(&self, v: &Values) -> [f64; 3] {
        let x = &v.poses[self.pose];
        let m = &v.landmarks[self.landmark];
        let b = (m.y - x.y).atan2(m.x - x.x) - x.theta;
        [normalize_angle(b - self.bearing), 0.0, 0.0]
    }

    fn linearize(&self, v: &Values) -> Linearized {
        let x = &v.poses[self.pose];
        let m = &v.landmarks[self.landmark];
        let (dx, dy) = (m.x - x.x, m.y - x.y);
        let q = (dx * dx + dy * dy).max(1e-300);
        let jp = [[dy / q, -dx / q, -1.0], [0.0; 3], [0.0; 3]];
        let jl = [[-dy / q, dx / q, 0.0], [0.0; 3], [0.0; 3]];
        let vars = [Var::Pose(self.pose), Var::Landmark(self.landmark)];
        Linearized::binary(1, self.residual(v), vars, [jp, jl])
    }

    /// Through `δ` alone: `factors::sight_hessian` of the bearing.
    fn curvature(&self, v: &Values, q: &[f64; 3]) -> Option<super::Curvature> {
        let (x, m) = (&v.poses[self.pose], &v.landmarks[self.landmark]);
        let h = super::sight_hessian([m.x - x.x, m.y - x.y], 0.0, q[0]);
        Some(super::sight_curvature(h, 2))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{Factor, check_jacobians};
    use crate::geometry::{Point2, Pose2};

    #[test]
    fn jacobians_match_central_differences() {
        let values = Values {
            poses: vec![Pose2::new(1.0, 2.0, -0.3)],
            landmarks: vec![Point2::new(4.0, -1.0)],
            ..Values::default()
        };
        let f = Factor::Bearing(BearingFactor {
            pose: 0,
            landmark: 0,
            bearing: -0.2,
            information: Information::scalar(0.02).unwrap(),
        });
        check_jacobians(&f, &values);
        crate::factors::check_curvature(&f, &values, &[-1.3, 0.0, 0.0]);
    }
}
