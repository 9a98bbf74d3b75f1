//! An absolute landmark position (a surveyed landmark, or an anchor for a landmark-only gauge).
//!
//! ```text
//! e = l − z        ∂e/∂l = I
//! ```

use super::{Information, Linearized, Var};
use crate::geometry::Point2;
use crate::graph::Values;

#[derive(Debug, Clone, PartialEq)]
pub struct LandmarkPriorFactor {
    pub landmark: usize,
    pub measurement: Point2,
    pub information: Information,
}

impl LandmarkPriorFactor {
    pub fn residual(&self, v: &Values) -> [f64; 3] {
        let l = &v.landmarks[self.landmark];
        [l.x - self.measurement.x, l.y - self.measurement.y, 0.0]
    }

    pub fn linearize(&self, v: &Values) -> Linearized {
        let j = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0; 3]];
        Linearized::unary(2, self.residual(v), Var::Landmark(self.landmark), j)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{Factor, check_jacobians};

    #[test]
    fn jacobians_match_central_differences() {
        let values = Values {
            poses: vec![],
            landmarks: vec![Point2::new(-2.0, 7.0)],
            biases: vec![],
        };
        let f = Factor::LandmarkPrior(LandmarkPriorFactor {
            landmark: 0,
            measurement: Point2::new(-1.0, 6.0),
            information: Information::from_sigmas(&[0.3, 0.3]).unwrap(),
        });
        check_jacobians(&f, &values);
    }
}
