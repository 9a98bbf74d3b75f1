//! An absolute heading (compass, magnetometer).
//!
//! ```text
//! z = θ + η        e = norm(θ − z)        ∂e/∂θ = 1
//! ```

use super::model::{FieldError, layout};
use super::{G2oLayout, Information, Linearized, Model, Var, VarKind, VarList};
use crate::geometry::normalize_angle;
use crate::graph::Values;

/// An absolute heading of one pose; residual in the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct CompassFactor {
    /// Index of the pose in [`Values::poses`].
    pub pose: usize,
    /// Heading, radians.
    pub measurement: f64,
    /// Information of the heading, 1×1 (rad⁻²).
    pub information: Information,
}

impl Model for CompassFactor {
    const NAME: &'static str = "compass";
    const G2O: &'static [G2oLayout] = &[layout(
            "GRAPHSLAM_COMPASS",
            &["pose", "theta", "I11"],
            &[VarKind::Pose],
            1,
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
            measurement: nums[0],
            information,
        })
    }
    fn to_g2o(&self, nums: &mut Vec<f64>) -> usize {
        nums.push(self.measurement);
        0
    }

    fn residual(&self, v: &Values) -> [f64; 3] {
        [
            normalize_angle(v.poses[self.pose].theta - self.measurement),
            0.0,
            0.0,
        ]
    }

    fn linearize(&self, v: &Values) -> Linearized {
        let j = [[0.0, 0.0, 1.0], [0.0; 3], [0.0; 3]];
        Linearized::unary(1, self.residual(v), Var::Pose(self.pose), j)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{Factor, check_jacobians};
    use crate::geometry::Pose2;

    #[test]
    fn jacobians_match_central_differences_across_the_wrap() {
        let values = Values {
            poses: vec![Pose2::new(3.0, -1.0, 3.1)],
            ..Values::default()
        };
        let f = Factor::Compass(CompassFactor {
            pose: 0,
            measurement: -3.1,
            information: Information::scalar(0.05).unwrap(),
        });
        check_jacobians(&f, &values);
        // 3.1 and −3.1 are 0.083 rad apart across ±π, not 6.2.
        assert!((f.residual(&values)[0] - (6.2 - std::f64::consts::TAU)).abs() < 1e-12);
    }
}
