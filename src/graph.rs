//! The problem: variables, factors, the initial estimate and, when known, the ground truth.
//!
//! Variables live in dense arrays addressed by small indices (`Values::poses[i]`, `Values::landmarks[j]`); the
//! ids a file uses are kept beside them (`pose_ids`, `landmark_ids`) and mapped to indices once, at load.

use crate::factors::{Factor, FactorKind, Information, Var};
use crate::geometry::{Point2, Pose2};

/// An estimate of every variable.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Values {
    /// Every pose, world frame, by pose index.
    pub poses: Vec<Pose2>,
    /// Every landmark position, world frame, by landmark index.
    pub landmarks: Vec<Point2>,
    /// Sensor offsets estimated with the map (e.g. a range bias), in their own units.
    pub biases: Vec<f64>,
}

impl Values {
    /// `x ← x ⊕ d` for one variable (additive on each coordinate, heading re-normalised).
    pub fn apply(&mut self, var: Var, d: &[f64]) {
        match var {
            Var::Pose(i) => self.poses[i] = self.poses[i].oplus(d),
            Var::Landmark(j) => {
                self.landmarks[j].x += d[0];
                self.landmarks[j].y += d[1];
            }
            Var::Bias(k) => self.biases[k] += d[0],
        }
    }
    /// Largest absolute change of any coordinate between two estimates of the same problem (heading
    /// differences normalised): the lab's convergence measure.
    pub fn max_change(&self, other: &Values) -> f64 {
        let mut m: f64 = 0.0;
        for (a, b) in self.poses.iter().zip(&other.poses) {
            m = m
                .max((a.x - b.x).abs())
                .max((a.y - b.y).abs())
                .max(crate::geometry::normalize_angle(a.theta - b.theta).abs());
        }
        for (a, b) in self.landmarks.iter().zip(&other.landmarks) {
            m = m.max((a.x - b.x).abs()).max((a.y - b.y).abs());
        }
        for (a, b) in self.biases.iter().zip(&other.biases) {
            m = m.max((a - b).abs());
        }
        m
    }
}

/// Ground truth, where a data set has it (simulated worlds, Vicon, RTK GPS). `None` marks an unknown entry.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GroundTruth {
    /// The true pose of each pose index (as long as [`Values::poses`]).
    pub poses: Vec<Option<Pose2>>,
    /// The true position of each landmark index (as long as [`Values::landmarks`]).
    pub landmarks: Vec<Option<Point2>>,
}

impl GroundTruth {
    /// Whether any pose has a truth.
    pub fn has_poses(&self) -> bool {
        self.poses.iter().any(Option::is_some)
    }
    /// Whether any landmark has a truth.
    pub fn has_landmarks(&self) -> bool {
        self.landmarks.iter().any(Option::is_some)
    }
}

/// Where something was read: a file of [`Origin::files`] and a 1-based line (0: not from one line).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Source {
    /// Index into [`Origin::files`].
    pub file: u32,
    /// 1-based line number; 0 when not from one line.
    pub line: u32,
}

/// Where a problem's factors and variables were read (empty for a simulated problem).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Origin {
    /// The files read, as given (a data set may span several).
    pub files: Vec<std::path::PathBuf>,
    /// Parallel to [`Problem::factors`].
    pub factors: Vec<Source>,
    /// The vertex line of each pose, or the first line that named it.
    pub poses: Vec<Source>,
    /// The vertex line of each landmark, or the first line that named it.
    pub landmarks: Vec<Source>,
}

impl Origin {
    /// `file:line` of a source, `None` when the problem was not read from a file.
    pub fn place(&self, src: Source) -> Option<String> {
        let file = self.files.get(src.file as usize)?;
        Some(match src.line {
            0 => file.display().to_string(),
            line => format!("{}:{line}", file.display()),
        })
    }
}

/// A factor graph with its initial estimate.
#[derive(Debug, Clone, Default)]
pub struct Problem {
    /// A short name for reports (the file stem or world name).
    pub name: String,
    /// Where each factor and variable was read.
    pub origin: Origin,
    /// The initial estimate the solver starts from (the file's, or filled in by [`crate::init`]).
    pub initial: Values,
    /// The id each pose had in its file.
    pub pose_ids: Vec<i64>,
    /// The id each landmark had in its file.
    pub landmark_ids: Vec<i64>,
    /// A name for each estimated sensor bias (e.g. `range offset of beacon 3`).
    pub bias_names: Vec<String>,
    /// Poses held fixed (the gauge). When none is fixed and no prior anchors the graph, the solver holds the
    /// first pose.
    pub fixed: Vec<bool>,
    /// The measurements, in file order; factor `k` is named by its index in errors and reports.
    pub factors: Vec<Factor>,
    /// Ground truth, when the data set has it.
    pub truth: Option<GroundTruth>,
    /// The time (s) of each pose where the data carry one (Plaza, UTIAS); empty otherwise. What trajectory
    /// files (TUM, CSV) stamp each pose with; without times they use the pose's index.
    pub pose_times: Vec<f64>,
}

/// A problem that refers to a variable it does not have.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProblemError {
    /// A factor's variable index is out of range.
    #[error("factor {factor} refers to {var:?}, which the problem does not have")]
    MissingVariable {
        /// The factor's index in [`Problem::factors`].
        factor: usize,
        /// The variable it refers to.
        var: Var,
    },
    /// A variable's estimate is NaN or infinite; the variable as [`Problem::describe`] names it.
    #[error("the estimate of {0} is not finite")]
    NotFinite(String),
    /// Values whose counts do not match the problem's.
    #[error("values have {values:?} (poses, landmarks, biases), the problem {problem:?}")]
    Shape {
        /// Poses, landmarks and biases in the values.
        values: (usize, usize, usize),
        /// Poses, landmarks and biases in the problem.
        problem: (usize, usize, usize),
    },
}

impl Problem {
    /// Number of poses.
    pub fn num_poses(&self) -> usize {
        self.initial.poses.len()
    }
    /// Number of landmarks.
    pub fn num_landmarks(&self) -> usize {
        self.initial.landmarks.len()
    }
    /// A readable name for a variable and where it was read: `pose 17 (id 1017) at run.g2o:20`.
    pub fn describe(&self, var: Var) -> String {
        let name = self.name(var);
        // Where the variable was read: its vertex line, or the first line that named it.
        let source = match var {
            Var::Pose(i) => self.origin.poses.get(i),
            Var::Landmark(j) => self.origin.landmarks.get(j),
            Var::Bias(_) => None,
        };
        match source.and_then(|&s| self.origin.place(s)) {
            Some(place) => format!("{name} at {place}"),
            None => name,
        }
    }
    /// A variable's name without its place: `pose 17 (id 1017)`.
    /// The id a file gives `var` (its index where the file gave none).
    pub fn file_id(&self, var: Var) -> i64 {
        let index = |i: usize| i64::try_from(i).unwrap_or(i64::MAX);
        match var {
            Var::Pose(i) => self.pose_ids.get(i).copied().unwrap_or_else(|| index(i)),
            Var::Landmark(j) => self
                .landmark_ids
                .get(j)
                .copied()
                .unwrap_or_else(|| index(j)),
            Var::Bias(k) => index(k),
        }
    }
    fn name(&self, var: Var) -> String {
        match var {
            Var::Pose(i) => match self.pose_ids.get(i) {
                Some(id) => format!("pose {i} (id {id})"),
                None => format!("pose {i}"),
            },
            Var::Landmark(j) => match self.landmark_ids.get(j) {
                Some(id) => format!("landmark {j} (id {id})"),
                None => format!("landmark {j}"),
            },
            Var::Bias(k) => match self.bias_names.get(k) {
                Some(name) => format!("bias {k} ({name})"),
                None => format!("bias {k}"),
            },
        }
    }
    /// `file:line` the factor `index` was read from, where known.
    pub fn factor_place(&self, index: usize) -> Option<String> {
        self.origin
            .factors
            .get(index)
            .and_then(|&s| self.origin.place(s))
    }

    /// A readable name for factor `index`: its kind and, when read from a file, `file:line`.
    pub fn describe_factor(&self, index: usize) -> String {
        let Some(f) = self.factors.get(index) else {
            return format!("factor {index}");
        };
        let vars: Vec<String> = f.vars().iter().map(|&v| self.name(v)).collect();
        let place = self.factor_place(index);
        let what = format!("{}: {}", f.kind().name(), vars.join(" → "));
        match place {
            Some(p) => format!("factor {index} ({what}, {p})"),
            None => format!("factor {index} ({what})"),
        }
    }
    /// Checks that every factor refers to existing variables and the estimate is finite.
    pub fn validate(&self) -> Result<(), ProblemError> {
        self.validate_values(&self.initial)
    }
    /// Checks that `values` has this problem's shape, that every factor refers to variables it has, and
    /// that every value is finite (what the solvers and the writers need).
    pub fn validate_values(&self, values: &Values) -> Result<(), ProblemError> {
        let shape = (
            values.poses.len(),
            values.landmarks.len(),
            values.biases.len(),
        );
        let want = (
            self.num_poses(),
            self.num_landmarks(),
            self.initial.biases.len(),
        );
        if shape != want {
            return Err(ProblemError::Shape {
                values: shape,
                problem: want,
            });
        }
        for (k, f) in self.factors.iter().enumerate() {
            for var in f.vars() {
                let ok = match var {
                    Var::Pose(i) => i < shape.0,
                    Var::Landmark(j) => j < shape.1,
                    Var::Bias(b) => b < shape.2,
                };
                if !ok {
                    return Err(ProblemError::MissingVariable { factor: k, var });
                }
            }
        }
        let not_finite = values
            .poses
            .iter()
            .position(|p| !p.is_finite())
            .map(Var::Pose)
            .or_else(|| {
                values
                    .landmarks
                    .iter()
                    .position(|l| !l.is_finite())
                    .map(Var::Landmark)
            })
            .or_else(|| {
                values
                    .biases
                    .iter()
                    .position(|b| !b.is_finite())
                    .map(Var::Bias)
            });
        match not_finite {
            Some(var) => Err(ProblemError::NotFinite(self.describe(var))),
            None => Ok(()),
        }
    }
    /// Number of factors of each kind, in [`FactorKind::ALL`] order.
    pub fn factor_counts(&self) -> Vec<(FactorKind, usize)> {
        FactorKind::ALL
            .iter()
            .map(|k| (*k, self.factors.iter().filter(|f| f.kind() == *k).count()))
            .filter(|(_, n)| *n > 0)
            .collect()
    }
    /// Replace the information of every factor of `kind`.
    pub fn set_information(&mut self, kind: FactorKind, info: Information) {
        for f in &mut self.factors {
            if f.kind() == kind {
                *f.information_mut() = info;
            }
        }
    }
    /// Poses the solver holds fixed: those marked fixed, or else the first pose when nothing else anchors the
    /// gauge (no pose prior and no landmark prior).
    pub fn gauge(&self) -> Vec<bool> {
        let mut fixed = self.fixed.clone();
        fixed.resize(self.num_poses(), false);
        let anchored = fixed.iter().any(|&f| f)
            || self
                .factors
                .iter()
                .any(|f| matches!(f.kind(), FactorKind::PosePrior | FactorKind::LandmarkPrior));
        if !anchored && !fixed.is_empty() {
            fixed[0] = true;
        }
        fixed
    }
    /// χ² of an estimate, without robust kernels.
    pub fn chi2(&self, values: &Values) -> f64 {
        self.factors.iter().map(|f| f.chi2(values)).sum()
    }
    /// Which blocks of the full information matrix Ω (every variable, none held) are nonzero: a block per
    /// variable on the diagonal and one for each pair of variables that share a factor.
    pub fn block_pattern(&self) -> BlockPattern {
        let (np, nb) = (self.num_poses(), self.initial.biases.len());
        // Ω's block order: poses, biases, then landmarks (the solver's layout with every variable free).
        let block = |v: Var| match v {
            Var::Pose(i) => i,
            Var::Bias(k) => np + k,
            Var::Landmark(j) => np + nb + j,
        };
        let n = np + nb + self.num_landmarks();
        let mut blocks: Vec<(usize, usize)> = (0..n).map(|b| (b, b)).collect();
        for f in &self.factors {
            let vars: Vec<usize> = f.vars().into_iter().map(block).collect();
            for (a, &r) in vars.iter().enumerate() {
                blocks.extend(vars[a + 1..].iter().flat_map(|&c| [(r, c), (c, r)]));
            }
        }
        blocks.sort_unstable();
        blocks.dedup();
        BlockPattern {
            pose_blocks: np + nb,
            landmark_blocks: self.num_landmarks(),
            blocks,
        }
    }
}

/// The nonzero blocks of Ω ([`Problem::block_pattern`]).
#[derive(Debug, Clone, PartialEq)]
pub struct BlockPattern {
    /// Pose and bias blocks, which come first.
    pub pose_blocks: usize,
    /// Landmark blocks, which come last.
    pub landmark_blocks: usize,
    /// Every nonzero block `(row, col)`, both triangles, sorted.
    pub blocks: Vec<(usize, usize)>,
}
