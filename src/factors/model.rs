//! What every factor kind declares: the [`Model`] trait, its g2o layout, and the hints it gives the initialiser.

use super::{Information, Linearized, MAX_VARS, Var};
use crate::geometry::{Point2, Pose2};
use crate::graph::Values;

/// The kind of a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum VarKind {
    /// A robot pose `(x, y, θ)`: 3 unknowns.
    Pose,
    /// A landmark position `(x, y)`: 2 unknowns.
    Landmark,
    /// A scalar sensor calibration (a range offset or scale): 1 unknown.
    Bias,
}

impl VarKind {
    /// The name used in error messages and reports: `pose`, `landmark` or `bias`.
    pub fn name(self) -> &'static str {
        match self {
            VarKind::Pose => "pose",
            VarKind::Landmark => "landmark",
            VarKind::Bias => "bias",
        }
    }
    /// The variable of this kind with index `i`.
    pub fn var(self, i: usize) -> Var {
        match self {
            VarKind::Pose => Var::Pose(i),
            VarKind::Landmark => Var::Landmark(i),
            VarKind::Bias => Var::Bias(i),
        }
    }
}

impl Var {
    /// Whether this is a pose, a landmark or a bias.
    pub fn kind(&self) -> VarKind {
        match self {
            Var::Pose(_) => VarKind::Pose,
            Var::Landmark(_) => VarKind::Landmark,
            Var::Bias(_) => VarKind::Bias,
        }
    }
    /// The index into the [`Values`] vector of its kind.
    pub fn index(&self) -> usize {
        match *self {
            Var::Pose(i) | Var::Landmark(i) | Var::Bias(i) => i,
        }
    }
}

/// The variables of one factor, without a heap allocation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VarList {
    len: u8,
    vars: [Var; MAX_VARS],
}

impl VarList {
    /// The variables in the order given (at most [`MAX_VARS`]; more panics).
    pub fn new(vars: &[Var]) -> Self {
        let mut out = Self {
            len: vars.len() as u8,
            vars: [Var::Pose(0); MAX_VARS],
        };
        out.vars[..vars.len()].copy_from_slice(vars);
        out
    }
}

impl std::ops::Deref for VarList {
    type Target = [Var];
    fn deref(&self) -> &[Var] {
        &self.vars[..self.len as usize]
    }
}

impl IntoIterator for VarList {
    type Item = Var;
    type IntoIter = std::iter::Take<std::array::IntoIter<Var, MAX_VARS>>;
    fn into_iter(self) -> Self::IntoIter {
        self.vars.into_iter().take(self.len as usize)
    }
}

/// One g2o line of a factor kind: `TAG ids… measurement… information…`.
#[derive(Debug, Clone, Copy)]
pub struct G2oLayout {
    /// The g2o tag that starts the line, e.g. `EDGE_SE2`.
    pub tag: &'static str,
    /// Field names after the tag: the ids, the measurement numbers, then the information's upper triangle.
    pub fields: &'static [&'static str],
    /// The kinds of the leading id fields, in [`Model::vars`] order.
    pub ids: &'static [VarKind],
    /// Dimension of the information matrix, given as its upper triangle row by row (g2o's order).
    pub info_dim: usize,
}

impl G2oLayout {
    /// Number of measurement numbers between the ids and the information.
    pub fn measurement_len(&self) -> usize {
        self.fields.len() - self.ids.len() - self.info_dim * (self.info_dim + 1) / 2
    }
}

/// What a factor tells the initialiser about poses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PoseHint {
    /// The factor says nothing about poses (e.g. a landmark sighting).
    None,
    /// A relative pose measurement between two poses ([`Model::propagate`] predicts either end).
    Link(usize, usize),
    /// An absolute pose.
    Prior(usize, Pose2),
}

/// What a factor tells the initialiser about a landmark.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LandmarkHint {
    /// Placed outright (a point seen from a pose, a range-bearing sighting, a prior).
    At(Point2),
    /// On a line of sight from `origin` at world angle `angle`.
    Line {
        /// The start of the line of sight: the observing pose's position (world frame).
        origin: Point2,
        /// The line's direction in the world frame, radians.
        angle: f64,
    },
    /// On a circle about `centre`.
    Circle {
        /// The circle's centre: the observing pose's position (world frame).
        centre: Point2,
        /// The circle's radius, metres.
        radius: f64,
    },
}

/// A field the measurement refuses, and why.
pub type FieldError = (&'static str, String);

/// A factor kind: its measurement model and everything the readers, writers and initialiser need to know.
/// Its struct also has a public field `information: Information` (Ω), which [`crate::factors::Factor`]
/// reaches directly.
pub trait Model: Sized {
    /// The name used on the command line and in reports.
    const NAME: &'static str;
    /// The g2o lines this kind is read from; [`Model::to_g2o`] says which one it is written as.
    const G2O: &'static [G2oLayout];

    /// The variables, in the order of the Jacobians (and of the layout's id fields).
    fn vars(&self) -> VarList;
    /// Replace the variable indices, in [`Model::vars`] order.
    fn set_vars(&mut self, vars: &[usize]);
    /// Residual `e` at `v` (unused rows zero).
    fn residual(&self, v: &Values) -> [f64; 3];
    /// Residual and Jacobians at `v`.
    fn linearize(&self, v: &Values) -> Linearized;
    /// Newton's term for where residuals stay large: `Σ_k q_k ∇²e_k` at `v` for the weights `q` (the
    /// factor's `w·Ωe`), over pairs of [`Model::vars`]. `None` (the default) where the model leaves it out:
    /// its residual is linear, or its second derivatives are not written, and Gauss-Newton's `JᵀΩJ` stands
    /// for that factor.
    fn curvature(&self, _v: &Values, _q: &[f64; 3]) -> Option<super::Curvature> {
        None
    }

    /// A factor from a g2o line of layout `G2O[layout]`: variable indices in [`Model::vars`] order, the
    /// measurement numbers, and the information. A value the model cannot take names its field.
    fn from_g2o(
        layout: usize,
        vars: &[usize],
        nums: &[f64],
        information: Information,
    ) -> Result<Self, FieldError>;
    /// Push the measurement numbers to write and return the layout's index (the ids are [`Model::vars`],
    /// the information follows).
    fn to_g2o(&self, nums: &mut Vec<f64>) -> usize;

    /// How this factor constrains poses, for the initialiser's spanning tree; [`PoseHint::None`] by default.
    fn pose_hint(&self) -> PoseHint {
        PoseHint::None
    }
    /// For a [`PoseHint::Link`]: the other end and its pose, from pose `from` at `x`.
    fn propagate(&self, _from: usize, _x: &Pose2) -> Option<(usize, Pose2)> {
        None
    }
    /// The landmark this factor places or constrains, at the poses (and biases) of `v`.
    fn landmark_hint(&self, _v: &Values) -> Option<(usize, LandmarkHint)> {
        None
    }
}

/// A g2o layout with ids of kinds `ids`, fields `fields` and information dimension `info_dim`.
pub(crate) const fn layout(
    tag: &'static str,
    fields: &'static [&'static str],
    ids: &'static [VarKind],
    info_dim: usize,
) -> G2oLayout {
    G2oLayout {
        tag,
        fields,
        ids,
        info_dim,
    }
}
