//! Relative pose between two poses: odometry or a loop closure (g2o `EDGE_SE2`, TORO `EDGE2`).
//!
//! Measurement `Z = (zx, zy, zθ)`, the pose of `Xⱼ` seen from `Xᵢ`. Residual, as g2o defines it:
//!
//! ```text
//! e = t2v(Z⁻¹ · (Xᵢ⁻¹ · Xⱼ))
//! e_t = R_zᵀ (Rᵢᵀ (tⱼ − tᵢ) − t_z),     e_θ = norm(θⱼ − θᵢ − θ_z)
//! ```
//!
//! Jacobians with `Rᵢᵀ = [[c, s], [−s, c]]`, `dRᵢᵀ/dθ = [[−s, c], [−c, −s]]`, `d = tⱼ − tᵢ`:
//!
//! ```text
//! ∂e_t/∂tᵢ = −R_zᵀRᵢᵀ    ∂e_t/∂θᵢ = R_zᵀ dRᵢᵀ/dθ d    ∂e_t/∂tⱼ = R_zᵀRᵢᵀ    ∂e_t/∂θⱼ = 0
//! ∂e_θ/∂θᵢ = −1          ∂e_θ/∂θⱼ = 1
//! ```
//!
//! Second derivatives (Newton's term, [`Model::curvature`]): `e_t = A d − R_zᵀt_z` with `A = Rᵀ(θᵢ + θ_z)`,
//! only through `θᵢ`: `∂²e_t/∂θᵢ² = −A d`, `∂²e_t/∂θᵢ∂tᵢ = −A'`, `∂²e_t/∂θᵢ∂tⱼ = A'`; `e_θ` is linear
//! (`factors::frame_curvature`).

use super::model::{FieldError, layout};
use super::{G2oLayout, Information, Linearized, Model, Var, VarKind, VarList, PoseHint};
use crate::geometry::{Pose2, normalize_angle};
use crate::graph::Values;

/// A relative-pose constraint `Xⱼ ⊖ Xᵢ = Z` (odometry or loop closure); residual and Jacobians in the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct BetweenFactor {
    /// Index of the reference pose `Xᵢ` in [`Values::poses`].
    pub i: usize,
    /// Index of the other pose `Xⱼ` in [`Values::poses`].
    pub j: usize,
    /// `Z`: the pose of `Xⱼ` in the frame of `Xᵢ` (metres, radians); set through
    /// [`BetweenFactor::set_measurement`], which keeps its rotation's sine and cosine with it.
    measurement: Pose2,
    /// Information of the residual `(e_x, e_y, e_θ)`, 3×3, in g2o's order (translation first, heading last).
    pub information: Information,
    /// `(sin θ_z, cos θ_z)`: every residual and linearization needs them, and they cost as much as the
    /// pose's own (a loop closure's large angle takes libm's slow path).
    rotation: (f64, f64),
}

impl BetweenFactor {
    /// The constraint `Xⱼ ⊖ Xᵢ = measurement` between poses `i` and `j`.
    pub fn new(i: usize, j: usize, measurement: Pose2, information: Information) -> Self {
        Self {
            i,
            j,
            measurement,
            information,
            rotation: measurement.theta.sin_cos(),
        }
    }

    /// `Z`, the pose of `Xⱼ` in the frame of `Xᵢ`.
    pub fn measurement(&self) -> &Pose2 {
        &self.measurement
    }

    /// Replace `Z`.
    pub fn set_measurement(&mut self, measurement: Pose2) {
        self.measurement = measurement;
        self.rotation = measurement.theta.sin_cos();
    }
}

impl Model for BetweenFactor {
    const NAME: &'static str = "between";
    const G2O: &'static [G2oLayout] = &[layout(
            "EDGE_SE2",
            &["i", "j", "dx", "dy", "dtheta", "I11", "I12", "I13", "I22", "I23", "I33"],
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
        Ok(Self::new(
            vars[0],
            vars[1],
            Pose2::new(nums[0], nums[1], nums[2]),
            information,
        ))
    }
    fn to_g2o(&self, nums: &mut Vec<f64>) -> usize {
        let z = &self.measurement;
        nums.extend([z.x, z.y, z.theta]);
        0
    }
    fn pose_hint(&self) -> PoseHint {
        PoseHint::Link(self.i, self.j)
    }
    /// `Xⱼ = Xᵢ · Z`, `Xᵢ = Xⱼ · Z⁻¹`.
    fn propagate(&self, from: usize, x: &Pose2) -> Option<(usize, Pose2)> {
        if from == self.i {
            Some((self.j, x.compose(&self.measurement)))
        } else {
            Some((self.i, x.compose(&self.measurement.inverse())))
        }
    }

    fn residual(&self, v: &Values) -> [f64; 3] {
        let z = &self.measurement;
        let d = v.poses[self.i].between(&v.poses[self.j]);
        let (sz, cz) = self.rotation;
        let (dx, dy) = (d.x - z.x, d.y - z.y);
        [
            cz * dx + sz * dy,
            -sz * dx + cz * dy,
            normalize_angle(d.theta - z.theta),
        ]
    }

    fn linearize(&self, v: &Values) -> Linearized {
        let xi = &v.poses[self.i];
        let xj = &v.poses[self.j];
        let (si, ci) = xi.theta.sin_cos();
        let (sz, cz) = self.rotation;
        let (dx, dy) = (xj.x - xi.x, xj.y - xi.y);
        // A = R_zᵀ Rᵢᵀ = Rᵀ(θᵢ + θ_z)
        let (sa, ca) = (si * cz + ci * sz, ci * cz - si * sz);
        // R_zᵀ dRᵢᵀ/dθ d = dA/dθᵢ d
        let dtx = -sa * dx + ca * dy;
        let dty = -ca * dx - sa * dy;
        let ji = [[-ca, -sa, dtx], [sa, -ca, dty], [0.0, 0.0, -1.0]];
        let jj = [[ca, sa, 0.0], [-sa, ca, 0.0], [0.0, 0.0, 1.0]];
        // The residual from the same sines and cosines ([`Model::residual`]'s arithmetic, step by step:
        // the same numbers bit for bit, two `sin_cos` fewer).
        let z = &self.measurement;
        let (bx, by) = (ci * dx + si * dy, -si * dx + ci * dy);
        let bt = normalize_angle(xj.theta - xi.theta);
        let (ex, ey) = (bx - z.x, by - z.y);
        let e = [
            cz * ex + sz * ey,
            -sz * ex + cz * ey,
            normalize_angle(bt - z.theta),
        ];
        Linearized::binary(
            3,
            e,
            [Var::Pose(self.i), Var::Pose(self.j)],
            [ji, jj],
        )
    }

    fn curvature(&self, v: &Values, q: &[f64; 3]) -> Option<super::Curvature> {
        let (xi, xj) = (&v.poses[self.i], &v.poses[self.j]);
        let phi = xi.theta + self.measurement.theta;
        let d = [xj.x - xi.x, xj.y - xi.y];
        Some(super::frame_curvature(phi, d, [q[0], q[1]]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{Factor, check_jacobians};

    #[test]
    fn jacobians_match_central_differences() {
        let info = Information::from_upper3([1.0, 0.0, 0.0, 1.0, 0.0, 1.0]).unwrap();
        let values = Values {
            poses: vec![Pose2::new(1.0, 2.0, 0.4), Pose2::new(3.0, -1.0, 2.5)],
            landmarks: vec![],
            biases: vec![],
        };
        let f = Factor::Between(BetweenFactor::new(0, 1, Pose2::new(0.5, -0.3, 1.9), info));
        check_jacobians(&f, &values);
        super::super::check_curvature(&f, &values, &[0.7, -1.3, 2.1]);
        let e = f.residual(&values);
        // Measured exactly: residual zero.
        let exact = values.poses[0].between(&values.poses[1]);
        let f0 = BetweenFactor::new(0, 1, exact, info);
        assert!(f0.residual(&values).iter().all(|r| r.abs() < 1e-12));
        assert!(e.iter().any(|r| r.abs() > 0.1));
    }
}
