//! Anonymous sightings: landmark measurements without a landmark id, waiting for data association.
//!
//! A [`Sighting`] is a range-bearing reading ([`RangeBearingFactor`], `h = (‖m − t‖, atan2(δy, δx) − θ)`)
//! or a point in the robot frame ([`PointFactor`], `h = Rᵀ(m − t)`, Victoria Park's trees) whose landmark
//! is not known. It is kept as the factor it becomes once associated; until then the factor's landmark index
//! means nothing. Where the true landmark is known (a simulated world written with `--hide-ids`, or a file
//! whose ids were dropped with [`hide_ids`]) it is kept beside the reading in [`Sighting::truth`], for
//! scoring only: the front end ([`crate::assoc`]) never reads it.
//!
//! [`RangeBearingFactor`]: crate::factors::RangeBearingFactor
//! [`PointFactor`]: crate::factors::PointFactor

use crate::factors::{Factor, FactorKind, Var};
use crate::geometry::Point2;
use crate::graph::{GroundTruth, Problem, Source};

/// One landmark reading without a landmark id.
#[derive(Debug, Clone, PartialEq)]
pub struct Sighting {
    /// A [`Factor::RangeBearing`] or [`Factor::Point`] from its pose; the landmark index is unused.
    pub factor: Factor,
    /// Where it was read (line 0: not from a file).
    pub source: Source,
    /// The true landmark's id, when known (scoring only).
    pub truth: Option<i64>,
}

impl Sighting {
    /// The pose the reading was taken from.
    pub fn pose(&self) -> usize {
        match self.factor.vars()[0] {
            Var::Pose(i) => i,
            _ => 0,
        }
    }
    /// Whether `factor` is a kind of sighting this module can hold (a 2-D measurement of a landmark from one
    /// pose, invertible for the landmark: range-bearing or a point in the robot frame).
    pub fn is_sighting(factor: &Factor) -> bool {
        matches!(factor.kind(), FactorKind::RangeBearing | FactorKind::Point)
    }
}

/// The anonymous sightings of a problem, in file order, with the true landmark positions known for
/// scoring (`GRAPHSLAM_TRUTH_LANDMARK` lines, or the truth of a problem whose ids were dropped).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Sightings {
    /// The sightings in file order (so in time order within a pose).
    pub list: Vec<Sighting>,
    /// True landmark positions by id.
    pub true_landmarks: Vec<(i64, Point2)>,
}

impl Sightings {
    /// Whether there is no sighting (the true landmarks are not counted).
    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }
    /// Whether every sighting carries its true landmark id.
    pub fn has_truth(&self) -> bool {
        !self.list.is_empty() && self.list.iter().all(|s| s.truth.is_some())
    }
    /// The true position of landmark `id`, when known.
    pub fn true_position(&self, id: i64) -> Option<Point2> {
        self.true_landmarks
            .iter()
            .find(|(i, _)| *i == id)
            .map(|(_, p)| *p)
    }
}

/// Why a problem's ids cannot be dropped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HideError {
    /// A factor other than a sighting involves a landmark; the string describes that factor.
    #[error(
        "{0} ties a landmark by id in a way association cannot rebuild (only range-bearing sightings and \
         points in the robot frame can have their ids dropped)"
    )]
    OtherLandmarkFactor(String),
}

/// Drop the landmark ids of every sighting of `problem`: the sightings leave the graph (with their true
/// landmark's file id as [`Sighting::truth`]), and so do the landmarks. The rest of the graph (odometry,
/// priors on poses, GPS, …) stays, reindexed. Landmarks tied by anything else (a bearing, a range, a prior)
/// are an error naming the factor.
pub fn hide_ids(problem: &Problem) -> Result<(Problem, Sightings), HideError> {
    let mut kept = Vec::new();
    let mut kept_src = Vec::new();
    let mut out = Sightings::default();
    for (k, f) in problem.factors.iter().enumerate() {
        let src = problem.origin.factors.get(k).copied().unwrap_or_default();
        let touches_landmark = f.vars().iter().any(|v| matches!(v, Var::Landmark(_)));
        if Sighting::is_sighting(f) {
            let j = f.vars()[1].index();
            let mut factor = f.clone();
            factor.set_vars(&[f.vars()[0].index(), 0]);
            out.list.push(Sighting {
                factor,
                source: src,
                truth: Some(problem.file_id(Var::Landmark(j))),
            });
        } else if touches_landmark {
            return Err(HideError::OtherLandmarkFactor(problem.describe_factor(k)));
        } else {
            kept.push(f.clone());
            kept_src.push(src);
        }
    }
    if let Some(t) = &problem.truth {
        for (j, p) in t.landmarks.iter().enumerate() {
            if let Some(p) = p {
                out.true_landmarks
                    .push((problem.file_id(Var::Landmark(j)), *p));
            }
        }
    }
    let mut p = problem.clone();
    p.factors = kept;
    if !p.origin.factors.is_empty() {
        p.origin.factors = kept_src;
    }
    p.origin.landmarks.clear();
    p.initial.landmarks.clear();
    p.landmark_ids.clear();
    if let Some(t) = &mut p.truth {
        *t = GroundTruth {
            poses: t.poses.clone(),
            landmarks: Vec::new(),
        };
    }
    Ok((p, out))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{self, SimOptions, World};

    #[test]
    fn hide_ids_moves_every_sighting_out_with_its_true_id() {
        let p = sim::simulate(World::Lab1, &SimOptions::default()).unwrap();
        let n_sight = p
            .factors
            .iter()
            .filter(|f| f.kind() == FactorKind::RangeBearing)
            .count();
        let (q, s) = hide_ids(&p).unwrap();
        assert_eq!(s.list.len(), n_sight);
        assert_eq!(q.num_landmarks(), 0);
        assert_eq!(q.factors.len(), p.factors.len() - n_sight);
        assert!(s.has_truth());
        assert_eq!(s.true_landmarks.len(), p.num_landmarks());
        q.validate().unwrap();
    }
}
