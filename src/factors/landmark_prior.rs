//! An absolute landmark position (a surveyed landmark, or an anchor for a landmark-only gauge).
//!
//! ```text
//! e = l − z        ∂e/∂l = I
//! ```

use super::model::{FieldError, layout};
use super::{G2oLayout, Information, Linearized, Model, Var, VarKind, VarList, LandmarkHint};
use crate::geometry::Point2;
use crate::graph::Values;

/// An absolute position of one landmark (world frame); residual in the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct LandmarkPriorFactor {
    /// Index of the landmark in [`Values::landmarks`].
    pub landmark: usize,
    /// The landmark's position in the world frame, metres.
    pub measurement: Point2,
    /// Information of the position residual `(e_x, e_y)`, 2×2 (m⁻²).
    pub information: Information,
}

impl Model for LandmarkPriorFactor {
    const NAME: &'static str = "landmark-prior";
    const G2O: &'static [G2oLayout] = &[layout(
            "EDGE_PRIOR_XY",
            &["landmark", "x", "y", "I11", "I12", "I22"],
            &[VarKind::Landmark],
            2,
        )];

    fn vars(&self) -> VarList {
        VarList::new(&[Var::Landmark(self.landmark)])
    }
    fn set_vars(&mut self, vars: &[usize]) {
        self.landmark = vars[0];
    }
    fn from_g2o(
        _layout: usize,
        vars: &[usize],
        nums: &[f64],
        information: Information,
    ) -> Result<Self, FieldError> {
        Ok(Self {
            landmark: vars[0],
            measurement: Point2::new(nums[0], nums[1]),
            information,
        })
    }
    fn to_g2o(&self, nums: &mut Vec<f64>) -> usize {
        nums.extend([self.measurement.x, self.measurement.y]);
        0
    }
    fn landmark_hint(&self, _v: &Values) -> Option<(usize, LandmarkHint)> {
        Some((self.landmark, LandmarkHint::At(self.measurement)))
    }

    fn residual(&self, v: &Values) -> [f64; 3] {
        let l = &v.landmarks[self.landmark];
        [l.x - self.measurement.x, l.y - self.measurement.y, 0.0]
    }

    fn linearize(&self, v: &Values) -> Linearized {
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
