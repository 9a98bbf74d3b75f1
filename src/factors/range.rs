//! Range only, to a beacon or landmark (UWB, radio, sonar), with an optional calibration estimated as
//! variables: a constant offset `b` and a scale `s`.
//!
//! With `δ = m − t` and `r = ‖δ‖`; `b` is the offset variable (0 when none is estimated) and `s` the scale
//! variable (1 when none is estimated):
//!
//! ```text
//! z = s·r + b + η          e = s·r + b − z
//! ∂e/∂t = −s·δᵀ/r   ∂e/∂θ = 0   ∂e/∂m = s·δᵀ/r   ∂e/∂b = 1   ∂e/∂s = r
//! ```
//!
//! A single range leaves a landmark on a circle: each landmark needs ranges from three or more poses that are
//! not collinear (initialised by trilateration). Offset and scale are separable from the map only when ranges
//! of different lengths are seen.

use super::model::{FieldError, layout};
use super::{G2oLayout, Information, LandmarkHint, Linearized, Model, Var, VarKind, VarList};
use crate::graph::Values;

/// A range from a pose to a landmark, optionally with offset and scale variables; math in the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeFactor {
    /// Index of the observing pose in [`Values::poses`].
    pub pose: usize,
    /// Index of the ranged landmark in [`Values::landmarks`].
    pub landmark: usize,
    /// The offset variable added to the predicted range, if one is estimated.
    pub bias: Option<usize>,
    /// The scale variable multiplying the true range, if one is estimated.
    pub scale: Option<usize>,
    /// The measured range `z`, metres.
    pub range: f64,
    /// Information of the range, 1×1 (m⁻²).
    pub information: Information,
}

impl RangeFactor {
    fn delta(&self, v: &Values) -> (f64, f64, f64) {
        let x = &v.poses[self.pose];
        let m = &v.landmarks[self.landmark];
        let (dx, dy) = (m.x - x.x, m.y - x.y);
        (dx, dy, dx.hypot(dy).max(1e-12))
    }

}

const PL: &[VarKind] = &[VarKind::Pose, VarKind::Landmark];
const PLB: &[VarKind] = &[VarKind::Pose, VarKind::Landmark, VarKind::Bias];
const PLBB: &[VarKind] = &[VarKind::Pose, VarKind::Landmark, VarKind::Bias, VarKind::Bias];

impl Model for RangeFactor {
    const NAME: &'static str = "range";
    /// Plain, with an offset variable, with a scale variable, with both (in that field order).
    const G2O: &'static [G2oLayout] = &[
        layout("GRAPHSLAM_RANGE", &["pose", "landmark", "range", "I11"], PL, 1),
        layout(
            "GRAPHSLAM_RANGE_BIASED",
            &["pose", "landmark", "bias", "range", "I11"],
            PLB,
            1,
        ),
        layout(
            "GRAPHSLAM_RANGE_SCALED",
            &["pose", "landmark", "scale", "range", "I11"],
            PLB,
            1,
        ),
        layout(
            "GRAPHSLAM_RANGE_AFFINE",
            &["pose", "landmark", "bias", "scale", "range", "I11"],
            PLBB,
            1,
        ),
    ];

    /// Pose, landmark, then the offset and the scale variables when estimated.
    fn vars(&self) -> VarList {
        let mut v = [Var::Pose(self.pose); super::MAX_VARS];
        v[1] = Var::Landmark(self.landmark);
        let mut n = 2;
        for k in [self.bias, self.scale].into_iter().flatten() {
            v[n] = Var::Bias(k);
            n += 1;
        }
        VarList::new(&v[..n])
    }
    fn set_vars(&mut self, vars: &[usize]) {
        self.pose = vars[0];
        self.landmark = vars[1];
        let mut rest = vars[2..].iter().copied();
        if self.bias.is_some() {
            self.bias = rest.next();
        }
        if self.scale.is_some() {
            self.scale = rest.next();
        }
    }
    fn from_g2o(
        layout: usize,
        vars: &[usize],
        nums: &[f64],
        information: Information,
    ) -> Result<Self, FieldError> {
        let (bias, scale) = match layout {
            0 => (None, None),
            1 => (Some(vars[2]), None),
            2 => (None, Some(vars[2])),
            _ => (Some(vars[2]), Some(vars[3])),
        };
        Ok(Self {
            pose: vars[0],
            landmark: vars[1],
            bias,
            scale,
            range: nums[0],
            information,
        })
    }
    fn to_g2o(&self, nums: &mut Vec<f64>) -> usize {
        nums.push(self.range);
        match (self.bias, self.scale) {
            (None, None) => 0,
            (Some(_), None) => 1,
            (None, Some(_)) => 2,
            (Some(_), Some(_)) => 3,
        }
    }
    /// A circle about the pose, its radius the range less the offset's current value.
    fn landmark_hint(&self, v: &Values) -> Option<(usize, LandmarkHint)> {
        let x = &v.poses[self.pose];
        let bias = self.bias.and_then(|k| v.biases.get(k)).copied();
        let circle = LandmarkHint::Circle {
            centre: x.translation(),
            radius: self.range - bias.unwrap_or(0.0),
        };
        Some((self.landmark, circle))
    }

    fn residual(&self, v: &Values) -> [f64; 3] {
        let (_, _, r) = self.delta(v);
        let b = self.bias.map_or(0.0, |k| v.biases[k]);
        let s = self.scale.map_or(1.0, |k| v.biases[k]);
        [s * r + b - self.range, 0.0, 0.0]
    }

    fn linearize(&self, v: &Values) -> Linearized {
        let (dx, dy, r) = self.delta(v);
        let s = self.scale.map_or(1.0, |k| v.biases[k]);
        let z = [[0.0; 3]; 3];
        let row = |a: f64, b: f64| [[a, b, 0.0], [0.0; 3], [0.0; 3]];
        let mut jac = vec![row(-s * dx / r, -s * dy / r), row(s * dx / r, s * dy / r)];
        if self.bias.is_some() {
            jac.push(row(1.0, 0.0));
        }
        if self.scale.is_some() {
            jac.push(row(r, 0.0));
        }
        jac.resize(super::MAX_VARS, z);
        Linearized::from_parts(1, self.residual(v), &self.vars(), &jac)
    }

    /// `e = s·r + b − z`: `s ∇²r` in `δ` (`factors::sight_hessian`), and with a scale variable
    /// `∂²e/∂s∂m = δᵀ/r = −∂²e/∂s∂t`; the offset enters linearly.
    fn curvature(&self, v: &Values, q: &[f64; 3]) -> Option<super::Curvature> {
        let (dx, dy, r) = self.delta(v);
        let s = self.scale.map_or(1.0, |k| v.biases[k]);
        let nvars = self.vars().len();
        let mut c = super::sight_curvature(super::sight_hessian([dx, dy], s * q[0], 0.0), nvars);
        if self.scale.is_some() {
            let k = nvars - 1;
            let (u, w) = (q[0] * dx / r, q[0] * dy / r);
            let pose = &mut c.blocks[super::Curvature::pair(0, k, nvars)];
            (pose[0][0], pose[1][0]) = (-u, -w);
            let landmark = &mut c.blocks[super::Curvature::pair(1, k, nvars)];
            (landmark[0][0], landmark[1][0]) = (u, w);
        }
        Some(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{Factor, check_jacobians};
    use crate::geometry::{Point2, Pose2};

    #[test]
    fn jacobians_match_central_differences_with_and_without_calibration() {
        let values = Values {
            poses: vec![Pose2::new(1.0, 2.0, 0.3)],
            landmarks: vec![Point2::new(-2.0, 6.0)],
            biases: vec![0.7, 1.05],
        };
        for (bias, scale) in [
            (None, None),
            (Some(0), None),
            (None, Some(1)),
            (Some(0), Some(1)),
        ] {
            let f = Factor::Range(RangeFactor {
                pose: 0,
                landmark: 0,
                bias,
                scale,
                range: 5.5,
                information: Information::scalar(0.2).unwrap(),
            });
            check_jacobians(&f, &values);
            crate::factors::check_curvature(&f, &values, &[-1.3, 0.0, 0.0]);
            let s = if scale.is_some() { 1.05 } else { 1.0 };
            let b = if bias.is_some() { 0.7 } else { 0.0 };
            assert!((f.residual(&values)[0] - (s * 5.0 + b - 5.5)).abs() < 1e-12);
            assert_eq!(
                f.vars().len(),
                2 + bias.is_some() as usize + scale.is_some() as usize
            );
        }
    }
}
