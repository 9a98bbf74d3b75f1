//! An absolute position fix (GPS, RTK, motion capture): g2o's `EDGE_SE2_XYPRIOR`.
//!
//! ```text
//! z = t + η,   η ~ N(0, Σ)        e = t − z        ∂e/∂t = I,  ∂e/∂θ = 0
//! ```

use super::{Information, Linearized, Var};
use crate::geometry::Point2;
use crate::graph::Values;

#[derive(Debug, Clone, PartialEq)]
pub struct GpsFactor {
    pub pose: usize,
    pub measurement: Point2,
    pub information: Information,
}

impl GpsFactor {
    pub fn residual(&self, v: &Values) -> [f64; 3] {
        let x = &v.poses[self.pose];
        [x.x - self.measurement.x, x.y - self.measurement.y, 0.0]
    }

    pub fn linearize(&self, v: &Values) -> Linearized {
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
