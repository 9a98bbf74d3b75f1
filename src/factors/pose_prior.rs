//! An absolute pose measurement or anchor (g2o `EDGE_SE2_PRIOR`).
//!
//! Residual, as g2o's `EdgeSE2Prior` defines it: `e = t2v(Z⁻¹ · X)`, that is
//!
//! ```text
//! e_t = R_zᵀ (t − t_z)      e_θ = norm(θ − θ_z)
//! ∂e_t/∂t = R_zᵀ            ∂e_θ/∂θ = 1
//! ```

use super::{Information, Linearized, Var};
use crate::geometry::{Pose2, normalize_angle};
use crate::graph::Values;

#[derive(Debug, Clone, PartialEq)]
pub struct PosePriorFactor {
    pub pose: usize,
    pub measurement: Pose2,
    pub information: Information,
}

impl PosePriorFactor {
    pub fn residual(&self, v: &Values) -> [f64; 3] {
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

    pub fn linearize(&self, v: &Values) -> Linearized {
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
