//! An absolute position fix (GPS, RTK, motion capture): g2o's `EDGE_SE2_XYPRIOR`.
//!
//! ```text
//! z = t + η,   η ~ N(0, Σ)        e = t − z        ∂e/∂t = I,  ∂e/∂θ = 0
//! ```

use super::model::{FieldError, layout};
use super::{G2oLayout, Information, Linearized, Model, Var, VarKind, VarList};
use crate::geometry::Point2;
use crate::graph::Values;

/// An absolute position of one pose (world frame); residual in the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct GpsFactor {
    /// Index of the pose in [`Values::poses`].
    pub pose: usize,
    /// The measured position of the pose in the world frame, metres.
    pub measurement: Point2,
    /// Information of the position residual `(e_x, e_y)`, 2×2 (m⁻²).
    pub information: Information,
}

impl Model for GpsFactor {
    const NAME: &'static str = "gps";
    const G2O: &'static [G2oLayout] = &[layout(
            "EDGE_PRIOR_SE2_XY",
            &["pose", "x", "y", "I11", "I12", "I22"],
            &[VarKind::Pose],
            2,
        )];

    fn vars(&self) -> VarList {
        VarList::new(&[Var::Pose(self.pose)])
    }
    fn set_vars(&mut self, vars: &[usize]) {
        self.pose = vars[0];
    }
    fn from_g2o(
        _layout: usize,
        vars: &[usize],
        nums: &[f64],
        information: Information,
    ) -> Result<Self, FieldError> {
        Ok(Self {
            pose: vars[0],
            measurement: Point2::new(nums[0], nums[1]),
            information,
        })
    }
    fn to_g2o(&self, nums: &mut Vec<f64>) -> usize {
        nums.extend([self.measurement.x, self.measurement.y]);
        0
    }

    fn residual(&self, v: &Values) -> [f64; 3] {
        let x = &v.poses[self.pose];
        [x.x - self.measurement.x, x.y - self.measurement.y, 0.0]
    }

    fn linearize(&self, v: &Values) -> Linearized {
        let j = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0; 3]];
        Linearized::unary(2, self.residual(v), Var::Pose(self.pose), j)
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
            poses: vec![Pose2::new(3.0, -1.0, 0.4)],
            ..Values::default()
        };
        let f = Factor::Gps(GpsFactor {
            pose: 0,
            measurement: Point2::new(2.5, -0.5),
            information: Information::from_sigmas(&[0.5, 0.5]).unwrap(),
        });
        check_jacobians(&f, &values);
        assert_eq!(f.residual(&values)[..2], [0.5, -0.5]);
    }
}
