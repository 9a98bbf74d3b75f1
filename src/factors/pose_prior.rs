//! An absolute pose measurement or anchor (g2o `EDGE_SE2_PRIOR`).
//!
//! Residual, as g2o's `EdgeSE2Prior` defines it: `e = t2v(Z⁻¹ · X)`, that is
//!
//! ```text
//! e_t = R_zᵀ (t − t_z)      e_θ = norm(θ − θ_z)
//! ∂e_t/∂t = R_zᵀ            ∂e_θ/∂θ = 1
//! ```

use super::model::{FieldError, layout};
use super::{G2oLayout, Information, Linearized, Model, Var, VarKind, VarList, PoseHint};
use crate::geometry::{Pose2, normalize_angle};
use crate::graph::Values;

/// An absolute pose (a measurement, or the gauge anchor); residual and Jacobians in the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct PosePriorFactor {
    /// Index of the pose in [`Values::poses`].
    pub pose: usize,
    /// The measured pose `Z` in the world frame (metres, radians).
    pub measurement: Pose2,
    /// Information of the residual `(e_x, e_y, e_θ)`, 3×3; translation in the frame of `Z`, as g2o has it.
    pub information: Information,
}

impl Model for PosePriorFactor {
    const NAME: &'static str = "pose-prior";
    const G2O: &'static [G2oLayout] = &[layout(
            "EDGE_PRIOR_SE2",
            &["pose", "x", "y", "theta", "I11", "I12", "I13", "I22", "I23", "I33"],
            &[VarKind::Pose],
            3,
        ),
        layout(
            "EDGE_SE2_PRIOR",
            &["pose", "x", "y", "theta", "I11", "I12", "I13", "I22", "I23", "I33"],
            &[VarKind::Pose],
            3,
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
            measurement: Pose2::new(nums[0], nums[1], nums[2]),
            information,
        })
    }
    fn to_g2o(&self, nums: &mut Vec<f64>) -> usize {
        let z = &self.measurement;
        nums.extend([z.x, z.y, z.theta]);
        0
    }
    fn pose_hint(&self) -> PoseHint {
        PoseHint::Prior(self.pose, self.measurement)
    }

    fn residual(&self, v: &Values) -> [f64; 3] {
        let x = &v.poses[self.pose];
        let z = &self.measurement;
        let (s, c) = z.theta.sin_cos();
        let (dx, dy) = (x.x - z.x, x.y - z.y);
        [
            c * dx + s * dy,
            -s * dx + c * dy,
            normalize_angle(x.theta - z.theta),
        ]
    }

    fn linearize(&self, v: &Values) -> Linearized {
        let (s, c) = self.measurement.theta.sin_cos();
        let j = [[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]];
        Linearized::unary(3, self.residual(v), Var::Pose(self.pose), j)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{Factor, check_jacobians};

    #[test]
    fn jacobians_match_central_differences() {
        let values = Values {
            poses: vec![Pose2::new(1.0, 2.0, 3.0)],
            landmarks: vec![],
            biases: vec![],
        };
        let f = Factor::PosePrior(PosePriorFactor {
            pose: 0,
            measurement: Pose2::new(0.5, 2.5, -3.0),
            information: Information::from_sigmas(&[0.1, 0.2, 0.05]).unwrap(),
        });
        check_jacobians(&f, &values);
    }
}
