//! Range and bearing to a landmark (the lab's sensor; Thrun's `h(x, m)`).
//!
//! With `δ = m − t` and `q = δᵀδ`:
//!
//! ```text
//! h(x, m) = (√q,  atan2(δy, δx) − θ)          e = h(x, m) − z   (bearing normalised)
//! ∂r/∂t = −δᵀ/√q      ∂r/∂θ = 0     ∂r/∂m = δᵀ/√q
//! ∂b/∂t = (δy, −δx)/q  ∂b/∂θ = −1   ∂b/∂m = (−δy, δx)/q
//! ```
//!
//! with measurement noise covariance `Q = diag(σ_r², σ_b²)`, information `Q⁻¹`.

use super::model::{FieldError, layout};
use super::{G2oLayout, Information, Linearized, Model, Var, VarKind, VarList, LandmarkHint};
use crate::geometry::{Point2, Pose2, normalize_angle};
use crate::graph::Values;

/// A range and bearing from a pose to a landmark (Thrun's sensor model); math in the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeBearingFactor {
    /// Index of the observing pose in [`Values::poses`].
    pub pose: usize,
    /// Index of the sighted landmark in [`Values::landmarks`].
    pub landmark: usize,
    /// Measured range, metres.
    pub range: f64,
    /// Measured bearing in the robot frame, radians (counter-clockwise from the heading).
    pub bearing: f64,
    /// Information `Q⁻¹` of `(range, bearing)`, 2×2.
    pub information: Information,
}

/// The predicted `(range, bearing)` of `m` from `x`.
pub fn predict(x: &Pose2, m: &Point2) -> (f64, f64) {
    let (dx, dy) = (m.x - x.x, m.y - x.y);
    (dx.hypot(dy), normalize_angle(dy.atan2(dx) - x.theta))
}

/// The landmark position that a sighting `(range, bearing)` from `x` implies (used for initialisation).
pub fn invert(x: &Pose2, range: f64, bearing: f64) -> Point2 {
    let a = x.theta + bearing;
    Point2::new(x.x + range * a.cos(), x.y + range * a.sin())
}

impl Model for RangeBearingFactor {
    const NAME: &'static str = "range-bearing";
    const G2O: &'static [G2oLayout] = &[layout(
            "GRAPHSLAM_RANGE_BEARING",
            &["pose", "landmark", "range", "bearing", "I11", "I12", "I22"],
            &[VarKind::Pose, VarKind::Landmark],
            2,
        )];

    fn vars(&self) -> VarList {
        VarList::new(&[Var::Pose(self.pose), Var::Landmark(self.landmark)])
    }
    fn set_vars(&mut self, vars: &[usize]) {
        self.pose = vars[0];
        self.landmark = vars[1];
    }
    fn from_g2o(
        _layout: usize,
        vars: &[usize],
        nums: &[f64],
        information: Information,
    ) -> Result<Self, FieldError> {
        let (range, bearing) = (nums[0], nums[1]);
        if range < 0.0 {
            return Err(("range", format!("range {range} is negative")));
        }
        Ok(Self {
            pose: vars[0],
            landmark: vars[1],
            range,
            bearing,
            information,
        })
    }
    fn to_g2o(&self, nums: &mut Vec<f64>) -> usize {
        nums.extend([self.range, self.bearing]);
        0
    }
    fn landmark_hint(&self, v: &Values) -> Option<(usize, LandmarkHint)> {
        let at = invert(&v.poses[self.pose], self.range, self.bearing);
        Some((self.landmark, LandmarkHint::At(at)))
    }

    fn residual(&self, v: &Values) -> [f64; 3] {
        let (r, b) = predict(&v.poses[self.pose], &v.landmarks[self.landmark]);
        [r - self.range, normalize_angle(b - self.bearing), 0.0]
    }

    fn linearize(&self, v: &Values) -> Linearized {
        let x = &v.poses[self.pose];
        let m = &v.landmarks[self.landmark];
        let (dx, dy) = (m.x - x.x, m.y - x.y);
        let q = (dx * dx + dy * dy).max(1e-300);
        let r = q.sqrt();
        let jp = [[-dx / r, -dy / r, 0.0], [dy / q, -dx / q, -1.0], [0.0; 3]];
        let jl = [[dx / r, dy / r, 0.0], [-dy / q, dx / q, 0.0], [0.0; 3]];
        Linearized::binary(
            2,
            self.residual(v),
            [Var::Pose(self.pose), Var::Landmark(self.landmark)],
            [jp, jl],
        )
    }

    /// Through `δ` alone (`θ` enters linearly): `factors::sight_hessian` weighted by the range's and the
    /// bearing's `q`.
    fn curvature(&self, v: &Values, q: &[f64; 3]) -> Option<super::Curvature> {
        let (x, m) = (&v.poses[self.pose], &v.landmarks[self.landmark]);
        let h = super::sight_hessian([m.x - x.x, m.y - x.y], q[0], q[1]);
        Some(super::sight_curvature(h, 2))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{Factor, check_jacobians};

    #[test]
    fn jacobians_match_central_differences() {
        let values = Values {
            poses: vec![Pose2::new(1.0, 2.0, 2.8)],
            landmarks: vec![Point2::new(-3.0, 2.5)],
            biases: vec![],
        };
        let f = Factor::RangeBearing(RangeBearingFactor {
            pose: 0,
            landmark: 0,
            range: 4.0,
            bearing: 0.3,
            information: Information::from_sigmas(&[0.1, 0.05]).unwrap(),
        });
        check_jacobians(&f, &values);
        crate::factors::check_curvature(&f, &values, &[0.7, -1.3, 0.0]);
    }

    #[test]
    fn invert_is_inverse_of_predict() {
        let x = Pose2::new(1.0, -2.0, 0.6);
        let m = invert(&x, 5.0, -1.1);
        let (r, b) = predict(&x, &m);
        assert!((r - 5.0).abs() < 1e-12 && (b + 1.1).abs() < 1e-12);
    }
}
