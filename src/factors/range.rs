//! Range only, to a beacon or landmark (UWB, radio, sonar), optionally with a constant range offset
//! estimated as a variable.
//!
//! With `δ = m − t` and `r = ‖δ‖`, and `b` the bias variable (0 when none is estimated):
//!
//! ```text
//! z = r + b + η          e = r + b − z
//! ∂e/∂t = −δᵀ/r   ∂e/∂θ = 0   ∂e/∂m = δᵀ/r   ∂e/∂b = 1
//! ```
//!
//! A single range leaves a landmark on a circle: each landmark needs ranges from three or more poses that are
//! not collinear (initialised by trilateration).

use super::{Information, Linearized, Var};
use crate::graph::Values;

#[derive(Debug, Clone, PartialEq)]
pub struct RangeFactor {
    pub pose: usize,
    pub landmark: usize,
    /// The bias variable added to the predicted range, if one is estimated.
    pub bias: Option<usize>,
    pub range: f64,
    pub information: Information,
}

impl RangeFactor {
    fn delta(&self, v: &Values) -> (f64, f64, f64) {
        let x = &v.poses[self.pose];
        let m = &v.landmarks[self.landmark];
        let (dx, dy) = (m.x - x.x, m.y - x.y);
        (dx, dy, dx.hypot(dy).max(1e-12))
    }

    pub fn residual(&self, v: &Values) -> [f64; 3] {
        let (_, _, r) = self.delta(v);
        let b = self.bias.map_or(0.0, |k| v.biases[k]);
        [r + b - self.range, 0.0, 0.0]
    }

    pub fn linearize(&self, v: &Values) -> Linearized {
        let (dx, dy, r) = self.delta(v);
        let jp = [[-dx / r, -dy / r, 0.0], [0.0; 3], [0.0; 3]];
        let jl = [[dx / r, dy / r, 0.0], [0.0; 3], [0.0; 3]];
        let e = self.residual(v);
        let (p, l) = (Var::Pose(self.pose), Var::Landmark(self.landmark));
        match self.bias {
            None => Linearized::binary(1, e, [p, l], [jp, jl]),
            Some(k) => {
                let jb = [[1.0, 0.0, 0.0], [0.0; 3], [0.0; 3]];
                Linearized::ternary(1, e, [p, l, Var::Bias(k)], [jp, jl, jb])
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{Factor, check_jacobians};
    use crate::geometry::{Point2, Pose2};

    #[test]
    fn jacobians_match_central_differences_with_and_without_bias() {
        let values = Values {
            poses: vec![Pose2::new(1.0, 2.0, 0.3)],
            landmarks: vec![Point2::new(-2.0, 6.0)],
            biases: vec![0.7],
        };
        for bias in [None, Some(0)] {
            let f = Factor::Range(RangeFactor {
                pose: 0,
                landmark: 0,
                bias,
                range: 5.5,
                information: Information::scalar(0.2).unwrap(),
            });
            check_jacobians(&f, &values);
            let want = 5.0 + if bias.is_some() { 0.7 } else { 0.0 } - 5.5;
            assert!((f.residual(&values)[0] - want).abs() < 1e-12);
        }
    }
}
