//! A landmark's position measured in the robot frame (g2o `EDGE_SE2_XY`; Victoria Park's `LANDMARK`).
//!
//! Measurement `z = (zx, zy)`: the landmark `l` in the frame of pose `X = (t, θ)`. Residual (g2o's):
//!
//! ```text
//! e = Rᵀ (l − t) − z
//! ∂e/∂t = −Rᵀ    ∂e/∂θ = dRᵀ/dθ (l − t)    ∂e/∂l = Rᵀ
//! ```
//!
//! Second derivatives (Newton's term, [`Model::curvature`]), only through `θ`: `∂²e/∂θ² = −Rᵀ(l − t)`,
//! `∂²e/∂θ∂t = −dRᵀ/dθ`, `∂²e/∂θ∂l = dRᵀ/dθ` (`factors::frame_curvature`).

use super::model::{FieldError, layout};
use super::{G2oLayout, Information, Linearized, Model, Var, VarKind, VarList, LandmarkHint};
use crate::geometry::Point2;
use crate::graph::Values;

/// A landmark position measured in the robot frame; residual and Jacobians in the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct PointFactor {
    /// Index of the observing pose in [`Values::poses`].
    pub pose: usize,
    /// Index of the sighted landmark in [`Values::landmarks`].
    pub landmark: usize,
    /// The landmark in the frame of the pose (x forward, y left), metres.
    pub measurement: Point2,
    /// Information of the residual `(e_x, e_y)` in the robot frame, 2×2 (m⁻²).
    pub information: Information,
}

impl Model for PointFactor {
    const NAME: &'static str = "point";
    const G2O: &'static [G2oLayout] = &[layout(
            "EDGE_SE2_XY",
            &["pose", "landmark", "x", "y", "I11", "I12", "I22"],
            &[VarKind::Pose, VarKind::Landmark],
            2,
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
            measurement: Point2::new(nums[0], nums[1]),
            information,
        })
    }
    fn to_g2o(&self, nums: &mut Vec<f64>) -> usize {
        nums.extend([self.measurement.x, self.measurement.y]);
        0
    }
    fn landmark_hint(&self, v: &Values) -> Option<(usize, LandmarkHint)> {
        let at = v.poses[self.pose].transform_point(&self.measurement);
        Some((self.landmark, LandmarkHint::At(at)))
    }

    fn residual(&self, v: &Values) -> [f64; 3] {
        let p = v.poses[self.pose].inverse_transform_point(&v.landmarks[self.landmark]);
        [p.x - self.measurement.x, p.y - self.measurement.y, 0.0]
    }

    fn linearize(&self, v: &Values) -> Linearized {
        let x = &v.poses[self.pose];
        let l = &v.landmarks[self.landmark];
        let (s, c) = x.theta.sin_cos();
        let (dx, dy) = (l.x - x.x, l.y - x.y);
        let jp = [
            [-c, -s, -s * dx + c * dy],
            [s, -c, -c * dx - s * dy],
            [0.0; 3],
        ];
        let jl = [[c, s, 0.0], [-s, c, 0.0], [0.0; 3]];
        Linearized::binary(
            2,
            self.residual(v),
            [Var::Pose(self.pose), Var::Landmark(self.landmark)],
            [jp, jl],
        )
    }

    fn curvature(&self, v: &Values, q: &[f64; 3]) -> Option<super::Curvature> {
        let (x, l) = (&v.poses[self.pose], &v.landmarks[self.landmark]);
        Some(super::frame_curvature(
            x.theta,
            [l.x - x.x, l.y - x.y],
            [q[0], q[1]],
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{Factor, check_jacobians};
    use crate::geometry::Pose2;

    #[test]
    fn jacobians_match_central_differences() {
        let values = Values {
            poses: vec![Pose2::new(1.0, 2.0, -2.4)],
            landmarks: vec![Point2::new(4.0, -1.5)],
            biases: vec![],
        };
        let f = Factor::Point(PointFactor {
            pose: 0,
            landmark: 0,
            measurement: Point2::new(1.0, 0.5),
            information: Information::from_upper2([3.0, 0.2, 1.0]).unwrap(),
        });
        check_jacobians(&f, &values);
        super::super::check_curvature(&f, &values, &[0.7, -1.3, 0.0]);
    }
}
