//! Python bindings of graphslam: read or simulate a problem, build one from numpy arrays, solve it, and get
//! the estimate back as numpy arrays. The Python-facing documentation is in `graphslam/_graphslam.pyi`;
//! this file only converts, so every number is the library's own (the same as the CLI's).

use graphslam::factors::between::BetweenFactor;
use graphslam::factors::range_bearing::RangeBearingFactor;
use graphslam::factors::{Factor, Information};
use graphslam::geometry::{Point2, Pose2};
use graphslam::graph::{Origin, Problem, Values};
use graphslam::io::noise_format::NoiseFormat;
use graphslam::io::trajectory::{Selection, write_trajectory_path};
use graphslam::io::{Format, RangeBias, ReadOptions};
use graphslam::lab::NoiseOverride;
use graphslam::report::SolveReport;
use graphslam::sim::{self, LabNoise, SimOptions, World};
use graphslam::solve::chordal::{self, InitMethod};
use graphslam::solve::{self, Algorithm, LinearSolver, RobustConfig, Solution};
use numpy::ndarray::Array2;
use numpy::{AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArrayLike2};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyList;
use std::path::PathBuf;
use std::time::Instant;

pyo3::create_exception!(
    _graphslam,
    ReadError,
    PyValueError,
    "A file could not be read: the message names the file, line and field."
);
pyo3::create_exception!(
    _graphslam,
    SolveError,
    PyRuntimeError,
    "The problem could not be solved (a variable nothing constrains, a numerical breakdown)."
);

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A factor graph with its initial estimate (and ground truth, where known).
#[pyclass(name = "Problem", module = "graphslam", frozen)]
struct PyProblem {
    inner: Problem,
    /// The lab's noise of a lab file or world (what --motion-noise overrides), kept for writing.
    lab_noise: Option<LabNoise>,
}

/// `(n, k)` numpy array of `rows`.
fn matrix<'py, const K: usize>(
    py: Python<'py>,
    rows: impl Iterator<Item = [f64; K]>,
) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = rows.flatten().collect();
    let n = flat.len() / K;
    Array2::from_shape_vec((n, K), flat)
        .expect("n·K entries")
        .into_pyarray(py)
}

fn pose_rows(poses: &[Pose2]) -> impl Iterator<Item = [f64; 3]> + '_ {
    poses.iter().map(|p| [p.x, p.y, p.theta])
}

fn point_rows(points: &[Point2]) -> impl Iterator<Item = [f64; 2]> + '_ {
    points.iter().map(|p| [p.x, p.y])
}

fn parse_algorithm(s: &str) -> PyResult<Algorithm> {
    Ok(match s {
        "lm" | "levenberg-marquardt" => Algorithm::LevenbergMarquardt,
        "gn" | "gauss-newton" => Algorithm::GaussNewton,
        "dogleg" => Algorithm::Dogleg,
        "graphslam" => Algorithm::Graphslam,
        _ => {
            return Err(value_error(format!(
                "unknown algorithm '{s}' (expected lm, gn, dogleg or graphslam)"
            )));
        }
    })
}

/// `robust` as given: None, one rule, or a list of rules.
fn robust_config(robust: Option<&Bound<'_, PyAny>>) -> PyResult<RobustConfig> {
    let mut config = RobustConfig::default();
    let Some(r) = robust else { return Ok(config) };
    let rules: Vec<String> = match r.extract::<String>() {
        Ok(one) => vec![one],
        Err(_) => r.extract()?,
    };
    for rule in &rules {
        config.add(rule).map_err(value_error)?;
    }
    Ok(config)
}

fn sigmas<const N: usize>(what: &str, s: Option<Vec<f64>>) -> PyResult<Option<[f64; N]>> {
    s.map(|v| {
        <[f64; N]>::try_from(v.as_slice())
            .map_err(|_| value_error(format!("{what}: expected {N} standard deviations")))
    })
    .transpose()
}

#[pymethods]
impl PyProblem {
    /// Build a problem from arrays (see the stubs for the layout of each array).
    #[staticmethod]
    #[pyo3(signature = (odometry, loop_closures=None, sightings=None, odometry_sigma=(0.05, 0.05, 0.01), loop_sigma=None, sighting_sigma=(0.1, 0.05)))]
    fn from_arrays(
        odometry: PyArrayLike2<'_, f64, AllowTypeChange>,
        loop_closures: Option<PyArrayLike2<'_, f64, AllowTypeChange>>,
        sightings: Option<PyArrayLike2<'_, f64, AllowTypeChange>>,
        odometry_sigma: (f64, f64, f64),
        loop_sigma: Option<(f64, f64, f64)>,
        sighting_sigma: (f64, f64),
    ) -> PyResult<Self> {
        let info3 = |what: &str, s: (f64, f64, f64)| {
            Information::from_sigmas(&[s.0, s.1, s.2])
                .map_err(|e| value_error(format!("{what}: {e}")))
        };
        let odo_info = info3("odometry_sigma", odometry_sigma)?;
        let loop_info = info3("loop_sigma", loop_sigma.unwrap_or(odometry_sigma))?;
        let rb_info = Information::from_sigmas(&[sighting_sigma.0, sighting_sigma.1])
            .map_err(|e| value_error(format!("sighting_sigma: {e}")))?;
        let odo = rows("odometry", &odometry, &["dx", "dy", "dtheta"])?;
        let n = odo.len() + 1;
        let mut poses = vec![Pose2::new(0.0, 0.0, 0.0)];
        let mut factors = Vec::new();
        for (k, r) in odo.iter().enumerate() {
            let m = Pose2::new(r[0], r[1], r[2]);
            poses.push(poses[k].compose(&m));
            factors.push(Factor::Between(BetweenFactor::new(k, k + 1, m, odo_info)));
        }
        if let Some(lc) = &loop_closures {
            let fields = ["i", "j", "dx", "dy", "dtheta"];
            for (k, r) in rows("loop_closures", lc, &fields)?.iter().enumerate() {
                let i = index("loop_closures", k, "i", r[0], n)?;
                let j = index("loop_closures", k, "j", r[1], n)?;
                let m = Pose2::new(r[2], r[3], r[4]);
                factors.push(Factor::Between(BetweenFactor::new(i, j, m, loop_info)));
            }
        }
        let mut landmark_ids: Vec<i64> = Vec::new();
        if let Some(s) = &sightings {
            let fields = ["pose", "landmark", "range", "bearing"];
            let rs = rows("sightings", s, &fields)?;
            for (k, r) in rs.iter().enumerate() {
                index("sightings", k, "pose", r[0], n)?;
                index("sightings", k, "landmark", r[1], usize::MAX)?;
                if r[2] <= 0.0 {
                    return Err(value_error(format!(
                        "sightings row {k}, field 'range': must be positive, got {}",
                        r[2]
                    )));
                }
                landmark_ids.push(r[1] as i64);
            }
            landmark_ids.sort_unstable();
            landmark_ids.dedup();
            for r in &rs {
                let landmark = landmark_ids
                    .binary_search(&(r[1] as i64))
                    .expect("listed above");
                factors.push(Factor::RangeBearing(RangeBearingFactor {
                    pose: r[0] as usize,
                    landmark,
                    range: r[2],
                    bearing: r[3],
                    information: rb_info,
                }));
            }
        }
        let mut problem = Problem {
            name: "arrays".into(),
            origin: Origin::default(),
            initial: Values {
                poses,
                landmarks: vec![Point2::new(0.0, 0.0); landmark_ids.len()],
                biases: Vec::new(),
            },
            pose_ids: (0..n as i64).collect(),
            landmark_ids,
            bias_names: Vec::new(),
            fixed: vec![false; n],
            factors,
            truth: None,
            pose_times: Vec::new(),
        };
        let known_landmarks = vec![false; problem.num_landmarks()];
        graphslam::init::initialize_missing(&mut problem, &vec![true; n], &known_landmarks)
            .map_err(value_error)?;
        Ok(Self {
            inner: problem,
            lab_noise: None,
        })
    }

    /// Short name (the file stem or the world's name).
    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }
    #[getter]
    fn num_poses(&self) -> usize {
        self.inner.num_poses()
    }
    #[getter]
    fn num_landmarks(&self) -> usize {
        self.inner.num_landmarks()
    }
    #[getter]
    fn num_factors(&self) -> usize {
        self.inner.factors.len()
    }
    /// `(num_poses, 3)` array of the initial estimate: x, y, θ.
    #[getter]
    fn initial_poses<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, pose_rows(&self.inner.initial.poses))
    }
    /// `(num_landmarks, 2)` array of the initial landmark positions.
    #[getter]
    fn initial_landmarks<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, point_rows(&self.inner.initial.landmarks))
    }
    /// `(num_poses, 3)` array of the true poses (NaN rows where unknown), None without ground truth.
    #[getter]
    fn truth_poses<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<f64>>> {
        let t = self.inner.truth.as_ref().filter(|t| t.has_poses())?;
        let nan = [f64::NAN; 3];
        Some(matrix(
            py,
            t.poses
                .iter()
                .map(|p| p.map_or(nan, |p| [p.x, p.y, p.theta])),
        ))
    }
    /// `(num_landmarks, 2)` array of the true landmarks (NaN rows where unknown), None without them.
    #[getter]
    fn truth_landmarks<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<f64>>> {
        let t = self.inner.truth.as_ref().filter(|t| t.has_landmarks())?;
        Some(matrix(
            py,
            t.landmarks
                .iter()
                .map(|p| p.map_or([f64::NAN; 2], |p| [p.x, p.y])),
        ))
    }
    /// Each pose's time in seconds where the data carry one (Plaza, UTIAS), else None.
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        (!self.inner.pose_times.is_empty())
            .then(|| PyArray1::from_vec(py, self.inner.pose_times.clone()))
    }
    /// χ² of the initial estimate (no robust kernels).
    fn chi2(&self) -> f64 {
        self.inner.chi2(&self.inner.initial)
    }

    /// Solve the problem from its initial estimate; see the stubs for every argument.
    #[pyo3(signature = (algorithm="lm", robust=None, max_iterations=None, tolerance=None, relative_decrease=None, linear_solver=None, init="file", refine=false, motion_noise=None, measurement_noise=None, reassociate=true))]
    #[allow(clippy::too_many_arguments)]
    fn solve(
        &self,
        py: Python<'_>,
        algorithm: &str,
        robust: Option<&Bound<'_, PyAny>>,
        max_iterations: Option<usize>,
        tolerance: Option<f64>,
        relative_decrease: Option<f64>,
        linear_solver: Option<&str>,
        init: &str,
        refine: bool,
        motion_noise: Option<Vec<f64>>,
        measurement_noise: Option<Vec<f64>>,
        reassociate: bool,
    ) -> PyResult<PyResult_> {
        let t0 = Instant::now();
        let algorithm = parse_algorithm(algorithm)?;
        let base = graphslam::lab::solve_options(algorithm, max_iterations, tolerance);
        let options = solve::Options {
            relative_decrease: relative_decrease.unwrap_or(base.relative_decrease),
            linear_solver: match linear_solver {
                None => base.linear_solver,
                Some("cholesky") => LinearSolver::Cholesky,
                Some("schur") => LinearSolver::Schur,
                Some(s) => {
                    return Err(value_error(format!(
                        "unknown linear solver '{s}' (expected cholesky or schur)"
                    )));
                }
            },
            robust: robust_config(robust)?,
            refine,
            ..base
        };
        let robust_given = !options.robust.is_plain();
        let init = InitMethod::parse(init).ok_or_else(|| {
            value_error(format!(
                "unknown init '{init}' (expected auto, file, odometry, spanning-tree or chordal)"
            ))
        })?;
        let mut options = options;
        options.robust.relaxed_start = init == InitMethod::Auto;
        let noise = NoiseOverride {
            motion: sigmas::<3>("motion_noise", motion_noise)?,
            measurement: sigmas::<2>("measurement_noise", measurement_noise)?,
        };
        let mut problem = self.inner.clone();
        if !noise.is_empty() {
            noise
                .apply(&mut problem, self.lab_noise)
                .map_err(value_error)?;
        }
        let solved = py.detach(|| {
            match init {
                InitMethod::File => {}
                InitMethod::Auto => {
                    problem.initial = chordal::auto_estimate(&problem, robust_given)?.1;
                }
                method => problem.initial = chordal::initial_estimate(&problem, method)?,
            }
            let solution = solve::solve(&problem, &options)?;
            // The CLI's second chance for rejected sightings (`--no-reassociate` there).
            let again = if reassociate {
                graphslam::assoc::reassociate::reassociate(
                    &problem,
                    &solution,
                    &options,
                    &Default::default(),
                )?
            } else {
                None
            };
            Ok::<_, graphslam::solve::SolveError>(match again {
                Some(r) => (r.problem, r.solution, r.moves),
                None => (problem, solution, Vec::new()),
            })
        });
        let (problem, solution, moves) = solved.map_err(|e| SolveError::new_err(e.to_string()))?;
        let mut report = SolveReport::new(&problem, &solution, t0.elapsed().as_secs_f64());
        if let Some(o) = &mut report.outliers {
            o.reassociated = moves;
        }
        let json = serde_json::to_string(&report).map_err(value_error)?;
        Ok(PyResult_ {
            solution,
            report,
            json,
            problem,
        })
    }

    /// Write the problem (its initial estimate) as a g2o file, or TORO for `.graph`.
    fn write(&self, path: PathBuf) -> PyResult<()> {
        graphslam::io::write_path_with_noise(
            &path,
            &self.inner,
            &self.inner.initial,
            self.lab_noise.as_ref(),
        )
        .map_err(|e| value_error(format!("cannot write {}: {e}", path.display())))
    }

    fn __repr__(&self) -> String {
        format!(
            "Problem('{}': {} poses, {} landmarks, {} factors{})",
            self.inner.name,
            self.inner.num_poses(),
            self.inner.num_landmarks(),
            self.inner.factors.len(),
            if self.inner.truth.is_some() {
                ", with ground truth"
            } else {
                ""
            }
        )
    }
}

/// The rows of a `(n, fields)` array, each value finite; errors name the row and field.
fn rows(
    what: &str,
    a: &PyArrayLike2<'_, f64, AllowTypeChange>,
    fields: &[&str],
) -> PyResult<Vec<Vec<f64>>> {
    let v = a.as_array();
    if v.ncols() != fields.len() {
        return Err(value_error(format!(
            "{what}: expected {} columns ({}), got an array of shape ({}, {})",
            fields.len(),
            fields.join(", "),
            v.nrows(),
            v.ncols()
        )));
    }
    let mut out = Vec::with_capacity(v.nrows());
    for (k, row) in v.rows().into_iter().enumerate() {
        let r: Vec<f64> = row.iter().copied().collect();
        if let Some(c) = r.iter().position(|x| !x.is_finite()) {
            return Err(value_error(format!(
                "{what} row {k}, field '{}': not a finite number ({})",
                fields[c], r[c]
            )));
        }
        out.push(r);
    }
    Ok(out)
}

/// A whole, non-negative index below `n`.
fn index(what: &str, row: usize, field: &str, x: f64, n: usize) -> PyResult<usize> {
    if x < 0.0 || x.fract() != 0.0 || x >= n as f64 || x > 1e15 {
        let limit = if n == usize::MAX {
            String::new()
        } else {
            format!(" below {n} (the odometry gives {n} poses)")
        };
        return Err(value_error(format!(
            "{what} row {row}, field '{field}': expected a whole number ≥ 0{limit}, got {x}"
        )));
    }
    Ok(x as usize)
}

/// A solved problem.
#[pyclass(name = "Result", module = "graphslam", frozen)]
struct PyResult_ {
    solution: Solution,
    report: SolveReport,
    json: String,
    problem: Problem,
}

#[pymethods]
impl PyResult_ {
    /// `(num_poses, 3)` array of the solved poses: x, y, θ.
    #[getter]
    fn poses<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, pose_rows(&self.solution.values.poses))
    }
    /// `(num_landmarks, 2)` array of the solved landmarks.
    #[getter]
    fn landmarks<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, point_rows(&self.solution.values.landmarks))
    }
    /// Estimated sensor biases (e.g. a range offset), in the problem's order.
    #[getter]
    fn biases<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.solution.values.biases.clone())
    }
    /// Final χ² = Σ eᵀΩe (with robust kernels: Σ ρ(eᵀΩe)).
    #[getter]
    fn chi2(&self) -> f64 {
        self.solution.summary.chi2_final
    }
    #[getter]
    fn chi2_initial(&self) -> f64 {
        self.solution.summary.chi2_initial
    }
    #[getter]
    fn iterations(&self) -> usize {
        self.solution.summary.iterations
    }
    #[getter]
    fn converged(&self) -> bool {
        self.solution.summary.converged
    }
    #[getter]
    fn stop_reason(&self) -> String {
        self.solution.summary.stop_reason.to_string()
    }
    /// Solver time (s), as the CLI's `seconds_optimize`.
    #[getter]
    fn seconds_optimize(&self) -> f64 {
        self.solution.summary.seconds_optimize
    }
    /// One dict per iteration (iteration 0: the initial estimate): iteration, chi2, step_max, step_norm,
    /// lambda or radius, rejected, seconds, pass.
    #[getter]
    fn trace<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let json = py.import("json")?;
        let text = serde_json::to_string(&self.solution.trace.iterations).map_err(value_error)?;
        json.call_method1("loads", (text,))?
            .cast_into::<PyList>()
            .map_err(Into::into)
    }
    /// The whole summary as a dict: the same keys and values as `graphslam solve --json`.
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        py.import("json")?
            .call_method1("loads", (self.json.as_str(),))
    }
    /// Mean absolute error of x, y (m) and θ (rad) against the ground truth; None without it.
    #[getter]
    fn mae(&self) -> Option<(f64, f64, f64)> {
        self.report.mae.map(|m| (m[0], m[1], m[2]))
    }
    /// Mean error (bias) of x, y, θ against the ground truth; None without it.
    #[getter]
    fn mean_error(&self) -> Option<(f64, f64, f64)> {
        self.report.mean_error.map(|m| (m[0], m[1], m[2]))
    }
    /// Absolute trajectory error (m): position RMSE after the best rigid alignment; None without truth.
    #[getter]
    fn ate(&self) -> Option<f64> {
        self.report.ate
    }
    /// Each factor's final robust weight, None without robust estimation.
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.solution
            .weights
            .clone()
            .map(|w| PyArray1::from_vec(py, w))
    }
    /// Write the solved trajectory (`.tum`, `.kitti` or `.csv`, stamped as `graphslam solve --trajectory`).
    fn write_trajectory(&self, path: PathBuf) -> PyResult<()> {
        let poses: Vec<_> = self
            .solution
            .values
            .poses
            .iter()
            .copied()
            .map(Some)
            .collect();
        write_trajectory_path(&path, &self.problem, &poses, Selection::All)
            .map_err(|e| value_error(format!("cannot write {}: {e}", path.display())))
    }
    fn __repr__(&self) -> String {
        format!(
            "Result(chi2 {:.6} -> {:.6}, {} iterations, {})",
            self.solution.summary.chi2_initial,
            self.solution.summary.chi2_final,
            self.solution.summary.iterations,
            self.solution.summary.stop_reason
        )
    }
}

/// Read a graph file or a data set (see the stubs).
#[pyfunction]
#[pyo3(signature = (path, format="auto", skip_unknown=false, range_bias="none", odometry_noise=None, range_sigma=None, bearing_sigma=None, range_scale=None, estimate_range_scale=false, noise_format=None))]
#[allow(clippy::too_many_arguments)]
fn read(
    py: Python<'_>,
    path: PathBuf,
    format: &str,
    skip_unknown: bool,
    range_bias: &str,
    odometry_noise: Option<Vec<f64>>,
    range_sigma: Option<f64>,
    bearing_sigma: Option<f64>,
    range_scale: Option<f64>,
    estimate_range_scale: bool,
    noise_format: Option<&str>,
) -> PyResult<PyProblem> {
    let format = Format::parse(format).ok_or_else(|| {
        value_error(format!(
            "unknown format '{format}' (expected one of: {})",
            Format::NAMES.join(", ")
        ))
    })?;
    let opts = ReadOptions {
        skip_unknown,
        range_bias: RangeBias::parse(range_bias).ok_or_else(|| {
            value_error(format!(
                "unknown range bias '{range_bias}' (expected none, shared or per-beacon)"
            ))
        })?,
        odometry_sigmas: sigmas::<3>("odometry_noise", odometry_noise)?,
        range_sigma,
        bearing_sigma,
        range_scale,
        estimate_range_scale,
        noise_format: noise_format
            .map(|f| {
                NoiseFormat::parse(f).ok_or_else(|| {
                    value_error(format!(
                        "unknown noise format '{f}' (expected toro, graph, g2o, cov or auto)"
                    ))
                })
            })
            .transpose()?,
    };
    let (problem, report) = py
        .detach(|| graphslam::io::read_path_with_report(&path, format, &opts))
        .map_err(|e| ReadError::new_err(e.to_string()))?;
    Ok(PyProblem {
        inner: problem,
        lab_noise: report.lab_noise,
    })
}

/// A simulated world with ground truth: "lab1", "lab2", "lab3" or "manhattan".
#[pyfunction]
#[pyo3(signature = (world, seed=1, poses=None))]
fn simulate(world: &str, seed: u64, poses: Option<usize>) -> PyResult<PyProblem> {
    if world == "manhattan" {
        let defaults = sim::manhattan::ManhattanOptions::default();
        let opts = sim::manhattan::ManhattanOptions {
            poses: poses.unwrap_or(defaults.poses),
            seed,
            ..defaults
        };
        let problem = sim::manhattan::manhattan(&opts).map_err(value_error)?;
        return Ok(PyProblem {
            inner: problem,
            lab_noise: None,
        });
    }
    let w = World::parse(world).ok_or_else(|| {
        value_error(format!(
            "unknown world '{world}' (expected lab1, lab2, lab3 or manhattan)"
        ))
    })?;
    if poses.is_some() {
        return Err(value_error(format!("poses is for manhattan, not {world}")));
    }
    let opts = SimOptions {
        seed,
        ..SimOptions::default()
    };
    let problem = sim::simulate(w, &opts).map_err(value_error)?;
    Ok(PyProblem {
        inner: problem,
        lab_noise: Some(sim::assumed_noise(w, &opts)),
    })
}

#[pymodule]
fn _graphslam(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyProblem>()?;
    m.add_class::<PyResult_>()?;
    m.add_function(wrap_pyfunction!(read, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add("ReadError", m.py().get_type::<ReadError>())?;
    m.add("SolveError", m.py().get_type::<SolveError>())?;
    Ok(())
}
