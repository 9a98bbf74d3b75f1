//! The lab's motion model from controls `u = (Δs, Δθ)` (Thrun, *Probabilistic Robotics*, ch. 11).
//!
//! The robot drives `Δs` along its heading, then turns by `Δθ`:
//!
//! ```text
//! g(u, x) = (x + Δs cos θ,  y + Δs sin θ,  θ + Δθ)
//! G = ∂g/∂x = [[1, 0, −Δs sin θ], [0, 1, Δs cos θ], [0, 0, 1]]
//! ```
//!
//! with motion noise covariance `R` (3×3, world frame), information `R⁻¹`. The factor between consecutive
//! poses is `e = xⱼ − g(u, xᵢ)` (heading normalised), with `∂e/∂xᵢ = −G` and `∂e/∂xⱼ = I`: exactly the
//! `[−G I]ᵀ R⁻¹ [−G I]` block that Thrun's `GraphSLAM_linearize` adds to Ω.

use super::model::{FieldError, layout};
use super::{G2oLayout, Information, Linearized, Model, Var, VarKind, VarList, PoseHint};
use crate::geometry::{Pose2, normalize_angle};
use crate::graph::Values;
use serde::{Deserialize, Serialize};

/// A control: distance driven along the heading, then heading change.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Control {
    /// Distance driven along the heading, metres.
    pub ds: f64,
    /// Heading change after the drive, radians.
    pub dtheta: f64,
}

impl Control {
    /// The motion model `g(u, x)`.
    pub fn apply(&self, x: &Pose2) -> Pose2 {
        let (s, c) = x.theta.sin_cos();
        Pose2::new(x.x + self.ds * c, x.y + self.ds * s, x.theta + self.dtheta)
    }
}

/// A motion-model factor between consecutive poses, `e = xⱼ − g(u, xᵢ)`; math in the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct OdometryFactor {
    /// Index of the pose before the control in [`Values::poses`].
    pub i: usize,
    /// Index of the pose after the control in [`Values::poses`].
    pub j: usize,
    /// The control `u` applied between the two poses.
    pub control: Control,
    /// Information `R⁻¹` of the motion noise, 3×3 in the world frame, order `(x, y, θ)`.
    pub information: Information,
}

impl Model for OdometryFactor {
    const NAME: &'static str = "odometry";
    const G2O: &'static [G2oLayout] = &[layout(
            "GRAPHSLAM_CONTROL",
            &["i", "j", "ds", "dtheta", "I11", "I12", "I13", "I22", "I23", "I33"],
            &[VarKind::Pose, VarKind::Pose],
            3,
        )];

    fn vars(&self) -> VarList {
        VarList::new(&[Var::Pose(self.i), Var::Pose(self.j)])
    }
    fn set_vars(&mut self, vars: &[usize]) {
        self.i = vars[0];
        self.j = vars[1];
    }
    fn from_g2o(
        _layout: usize,
        vars: &[usize],
        nums: &[f64],
        information: Information,
    ) -> Result<Self, FieldError> {
        Ok(Self {
            i: vars[0],
            j: vars[1],
            control: Control {
                ds: nums[0],
                dtheta: nums[1],
            },
            information,
        })
    }
    fn to_g2o(&self, nums: &mut Vec<f64>) -> usize {
        nums.extend([self.control.ds, self.control.dtheta]);
        0
    }
    fn pose_hint(&self) -> PoseHint {
        PoseHint::Link(self.i, self.j)
    }
    /// `Xⱼ = g(u, Xᵢ)`; backwards `θᵢ = θⱼ − Δθ`, `tᵢ = tⱼ − Δs (cos θᵢ, sin θᵢ)`.
    fn propagate(&self, from: usize, x: &Pose2) -> Option<(usize, Pose2)> {
        if from == self.i {
            return Some((self.j, self.control.apply(x)));
        }
        let th = x.theta - self.control.dtheta;
        let (s, c) = th.sin_cos();
        let ds = self.control.ds;
        Some((self.i, Pose2::new(x.x - ds * c, x.y - ds * s, th)))
    }

    fn residual(&self, v: &Values) -> [f64; 3] {
        let g = self.control.apply(&v.poses[self.i]);
        let xj = &v.poses[self.j];
        [xj.x - g.x, xj.y - g.y, normalize_angle(xj.theta - g.theta)]
    }

    fn linearize(&self, v: &Values) -> Linearized {
        let (s, c) = v.poses[self.i].theta.sin_cos();
        let ds = self.control.ds;
        let ji = [[-1.0, 0.0, ds * s], [0.0, -1.0, -ds * c], [0.0, 0.0, -1.0]];
        let jj = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        Linearized::binary(
            3,
            self.residual(v),
            [Var::Pose(self.i), Var::Pose(self.j)],
            [ji, jj],
        )
    }

    /// `e = xⱼ − g(u, xᵢ)` is curved only in `θᵢ`: `∂²e/∂θᵢ² = (Δs cos θᵢ, Δs sin θᵢ, 0)`.
    fn curvature(&self, v: &Values, q: &[f64; 3]) -> Option<super::Curvature> {
        let (s, c) = v.poses[self.i].theta.sin_cos();
        let mut blocks = [[[0.0; 3]; 3]; super::MAX_PAIRS];
        blocks[super::Curvature::pair(0, 0, 2)][2][2] = self.control.ds * (q[0] * c + q[1] * s);
        Some(super::Curvature { blocks })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{Factor, check_jacobians};

    #[test]
    fn jacobians_match_central_differences() {
        let values = Values {
            poses: vec![Pose2::new(1.0, 2.0, 0.9), Pose2::new(1.5, 3.1, 1.4)],
            landmarks: vec![],
            biases: vec![],
        };
        let f = Factor::Odometry(OdometryFactor {
            i: 0,
            j: 1,
            control: Control {
                ds: 1.2,
                dtheta: 0.4,
            },
            information: Information::from_sigmas(&[0.1, 0.1, 0.05]).unwrap(),
        });
        check_jacobians(&f, &values);
        crate::factors::check_curvature(&f, &values, &[0.7, -1.3, 2.1]);
    }

    #[test]
    fn motion_model_drives_along_heading() {
        let x = Control {
            ds: 2.0,
            dtheta: 0.5,
        }
        .apply(&Pose2::new(1.0, 1.0, std::f64::consts::FRAC_PI_2));
        assert!((x.x - 1.0).abs() < 1e-12 && (x.y - 3.0).abs() < 1e-12);
        assert!((x.theta - (std::f64::consts::FRAC_PI_2 + 0.5)).abs() < 1e-12);
    }
}
