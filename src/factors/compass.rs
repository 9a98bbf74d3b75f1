//! An absolute heading (compass, magnetometer).
//!
//! ```text
//! z = θ + η        e = norm(θ − z)        ∂e/∂θ = 1
//! ```

use super::{Information, Linearized, Var};
use crate::geometry::normalize_angle;
use crate::graph::Values;

#[derive(Debug, Clone, PartialEq)]
pub struct CompassFactor {
    pub pose: usize,
    /// Heading, radians.
    pub measurement: f64,
    pub information: Information,
}

impl CompassFactor {
    pub fn residual(&self, v: &Values) -> [f64; 3] {
        [
            normalize_angle(v.poses[self.pose].theta - self.measurement),
            0.0,
            0.0,
        ]
    }

    pub fn linearize(&self, v: &Values) -> Linearized {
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
