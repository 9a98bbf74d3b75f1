//! A gyro's angular rate integrated over one step: a relative heading between consecutive poses.
//!
//! ```text
//! z = ω, measured over Δt:   Δθ = ω·Δt
//! e = norm(θⱼ − θᵢ − ω·Δt)   ∂e/∂θᵢ = −1,  ∂e/∂θⱼ = 1
//! ```
//!
//! A rate noise σ_ω gives a heading noise σ_ω·Δt; the information is stored for the heading.

use super::model::{FieldError, layout};
use super::{G2oLayout, Information, Linearized, Model, Var, VarKind, VarList};
use crate::geometry::normalize_angle;
use crate::graph::Values;

/// A heading change between two poses from an integrated gyro rate; residual in the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct GyroFactor {
    /// Index of the earlier pose in [`Values::poses`].
    pub i: usize,
    /// Index of the later pose in [`Values::poses`].
    pub j: usize,
    /// Angular rate, rad/s.
    pub rate: f64,
    /// Time between the two poses, s.
    pub dt: f64,
    /// Information of the integrated heading change.
    pub information: Information,
}

impl Model for GyroFactor {
    const NAME: &'static str = "gyro";
    const G2O: &'static [G2oLayout] = &[layout(
            "GRAPHSLAM_GYRO",
            &["i", "j", "rate", "dt", "I11"],
            &[VarKind::Pose, VarKind::Pose],
            1,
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
        let (rate, dt) = (nums[0], nums[1]);
        if dt <= 0.0 {
            return Err(("dt", format!("time step {dt} is not positive")));
        }
        Ok(Self {
            i: vars[0],
            j: vars[1],
            rate,
            dt,
            information,
        })
    }
    fn to_g2o(&self, nums: &mut Vec<f64>) -> usize {
        nums.extend([self.rate, self.dt]);
        0
    }

    fn residual(&self, v: &Values) -> [f64; 3] {
        let d = v.poses[self.j].theta - v.poses[self.i].theta - self.rate * self.dt;
        [normalize_angle(d), 0.0, 0.0]
    }

    fn linearize(&self, v: &Values) -> Linearized {
        let ji = [[0.0, 0.0, -1.0], [0.0; 3], [0.0; 3]];
        let jj = [[0.0, 0.0, 1.0], [0.0; 3], [0.0; 3]];
        Linearized::binary(
            1,
            self.residual(v),
            [Var::Pose(self.i), Var::Pose(self.j)],
            [ji, jj],
        )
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
            poses: vec![Pose2::new(0.0, 0.0, 0.2), Pose2::new(1.0, 0.0, 0.5)],
            ..Values::default()
        };
        let f = Factor::Gyro(GyroFactor {
            i: 0,
            j: 1,
            rate: 0.25,
            dt: 1.0,
            information: Information::scalar(0.01).unwrap(),
        });
        check_jacobians(&f, &values);
        assert!((f.residual(&values)[0] - 0.05).abs() < 1e-12);
    }
}
