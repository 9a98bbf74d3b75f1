//! factrs 0.3 Levenberg-Marquardt on a 2D g2o pose graph, timed in-process, for graphslam's benchmark table.
//!
//! The graph is read with factrs' own loader, `factrs::utils::load_g20`, which keeps `VERTEX_SE2` and
//! `EDGE_SE2` lines and anchors the gauge with a prior (covariance 1e-6) on the second pose it reads. Files
//! with landmarks (`VERTEX_XY`, `EDGE_SE2_XY`) are refused: that loader does not read them.
//!
//! Timing covers `Optimizer::optimize` only (it includes factrs' one-time sparsity analysis); loading is
//! excluded. factrs stops on its default tolerances (relative and absolute error decrease 1e-6) or after
//! `max_iterations` (default 100, as for the other tools).
//!
//! χ² is reported as g2o defines it, Σ eᵀΩe over the file's `EDGE_SE2` lines with
//! e = t2v(Z⁻¹ · Xᵢ⁻¹ Xⱼ) (angle wrapped to (−π, π]), evaluated here on factrs' estimates from this
//! program's own read of the file; factrs' own objective (2 × its error, which uses the SE(2) logarithm and
//! includes its anchoring prior) is printed as `chi2_*_factrs`.
//!
//! usage: factrs-cmp FILE [max_iterations]
//! prints one JSON line: dataset, tool, chi2_initial, chi2_final, iterations, seconds_optimize (+ sizes).

use factrs::containers::Values;
use factrs::optimizers::{LevenMarquardt, LevenParams, OptError, OptObserver, Optimizer};
use factrs::utils::{X, load_g20};
use factrs::variables::SE2;
use std::cell::Cell;
use std::process::ExitCode;
use std::rc::Rc;
use std::time::Instant;

/// One `EDGE_SE2` line: from, to, measurement (x, y, θ), information (upper triangle, row-major).
struct Edge {
    from: u32,
    to: u32,
    z: [f64; 3],
    info: [f64; 6],
}

/// Reads the edges again, independently of factrs, to evaluate g2o's χ².
fn read_edges(path: &str) -> Result<(Vec<Edge>, usize), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let mut edges = Vec::new();
    let mut poses = 0;
    for (n, line) in text.lines().enumerate() {
        let t: Vec<&str> = line.split_whitespace().collect();
        let num = |i: usize| -> Result<f64, String> {
            let s = t
                .get(i)
                .ok_or_else(|| format!("{path}:{}: field {i} missing", n + 1))?;
            let v: f64 = s
                .parse()
                .map_err(|_| format!("{path}:{}: field {i}: not a number '{s}'", n + 1))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(format!("{path}:{}: field {i}: not finite", n + 1))
            }
        };
        let id = |i: usize| -> Result<u32, String> {
            let s = t
                .get(i)
                .ok_or_else(|| format!("{path}:{}: field {i} missing", n + 1))?;
            s.parse()
                .map_err(|_| format!("{path}:{}: field {i}: not an id '{s}'", n + 1))
        };
        match t.first().copied() {
            Some("VERTEX_SE2") => poses += 1,
            Some("EDGE_SE2") => edges.push(Edge {
                from: id(1)?,
                to: id(2)?,
                z: [num(3)?, num(4)?, num(5)?],
                info: [num(6)?, num(7)?, num(8)?, num(9)?, num(10)?, num(11)?],
            }),
            Some(tag @ ("VERTEX_XY" | "EDGE_SE2_XY")) => {
                return Err(format!(
                    "{path}:{}: {tag}: factrs' g2o loader reads pose graphs only",
                    n + 1
                ));
            }
            _ => {}
        }
    }
    Ok((edges, poses))
}

fn wrap(a: f64) -> f64 {
    a.sin().atan2(a.cos())
}

/// g2o's χ² of the estimate `values` over `edges`.
fn chi2_g2o(edges: &[Edge], values: &Values) -> Result<f64, String> {
    let pose = |id: u32| -> Result<(f64, f64, f64), String> {
        let p: &SE2 = values
            .get(X(id))
            .ok_or_else(|| format!("pose {id} missing from factrs' values"))?;
        Ok((p.x(), p.y(), p.theta()))
    };
    let mut total = 0.0;
    for e in edges {
        let (xi, yi, ti) = pose(e.from)?;
        let (xj, yj, tj) = pose(e.to)?;
        // Xᵢ⁻¹ Xⱼ
        let (c, s) = (ti.cos(), ti.sin());
        let (dx, dy) = (xj - xi, yj - yi);
        let (rx, ry, rt) = (c * dx + s * dy, -s * dx + c * dy, tj - ti);
        // Z⁻¹ (Xᵢ⁻¹ Xⱼ)
        let (c, s) = (e.z[2].cos(), e.z[2].sin());
        let (dx, dy) = (rx - e.z[0], ry - e.z[1]);
        let r = [c * dx + s * dy, -s * dx + c * dy, wrap(rt - e.z[2])];
        let [a, b, cc, d, f, g] = e.info;
        let o = [[a, b, cc], [b, d, f], [cc, f, g]];
        for i in 0..3 {
            for j in 0..3 {
                total += r[i] * o[i][j] * r[j];
            }
        }
    }
    Ok(total)
}

/// Counts the accepted steps (factrs' optimizer does not return the count).
struct StepCounter(Rc<Cell<usize>>);

impl OptObserver for StepCounter {
    fn on_step(&self, _values: &Values, idx: i64) {
        self.0.set(idx.max(0) as usize);
    }
}

fn params(max_iterations: usize) -> LevenParams {
    let mut p = LevenParams::default();
    p.base.max_iterations = max_iterations;
    p
}

fn json_num(x: f64) -> String {
    if x.is_finite() {
        format!("{x}")
    } else {
        "null".to_string()
    }
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .ok_or("usage: factrs-cmp FILE [max_iterations]")?;
    let max_iterations: usize = match args.get(2) {
        Some(s) => s
            .parse()
            .map_err(|_| format!("max_iterations: not a number '{s}'"))?,
        None => 100,
    };
    let (edges, poses) = read_edges(path)?;

    let (graph, initial) = load_g20(path);
    let graph_factors = graph.len();
    let chi2_initial = chi2_g2o(&edges, &initial)?;
    let error_initial = graph.error(&initial);

    let steps = Rc::new(Cell::new(0));
    let mut optimizer = LevenMarquardt::new(params(max_iterations), graph);
    optimizer.add_observer(StepCounter(steps.clone()));
    let t0 = Instant::now();
    let result = optimizer.optimize(initial.clone());
    let seconds = t0.elapsed().as_secs_f64();
    let iterations = steps.get();

    let (values, stop) = match result {
        Ok(v) => (v, "converged"),
        Err(OptError::MaxIterations(v)) => (v, "max-iterations"),
        Err(OptError::FailedToStep) => {
            // LM found no acceptable step (λ above its maximum); factrs drops the estimate in that case, so
            // recover it (outside the timing) by replaying the accepted steps, which is deterministic.
            let (graph, _) = load_g20(path);
            let mut replay = LevenMarquardt::new(params(iterations), graph);
            let v = match replay.optimize(initial) {
                Ok(v) | Err(OptError::MaxIterations(v)) => v,
                Err(e) => return Err(format!("factrs replay failed: {e:?}")),
            };
            (v, "failed-to-step")
        }
        Err(e) => return Err(format!("factrs failed: {e:?}")),
    };
    let chi2_final = chi2_g2o(&edges, &values)?;
    let error_final = optimizer.graph().error(&values);

    let dataset = std::path::Path::new(path)
        .file_name()
        .map(|s| s.to_string_lossy().into_owned());
    let dataset = dataset.unwrap_or_else(|| path.clone()).replace('"', "");
    println!(
        "{{\"dataset\": \"{dataset}\", \"tool\": \"factrs\", \"algorithm\": \"levenberg-marquardt\", \
         \"poses\": {poses}, \"landmarks\": 0, \"edges\": {}, \"factors\": {graph_factors}, \
         \"chi2_initial\": {}, \"chi2_final\": {}, \"chi2_initial_factrs\": {}, \"chi2_final_factrs\": {}, \
         \"iterations\": {iterations}, \"stop\": \"{stop}\", \"seconds_optimize\": {}}}",
        edges.len(),
        json_num(chi2_initial),
        json_num(chi2_final),
        json_num(2.0 * error_initial),
        json_num(2.0 * error_final),
        json_num(seconds),
    );
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("factrs-cmp: {e}");
            ExitCode::FAILURE
        }
    }
}
