//! The chordal relaxation of a graph with landmarks: every heading, position and landmark at once.
//!
//! A pose graph's loops are closed by relative rotations, which `chordal`'s heading step relaxes alone. A
//! landmark graph (Victoria Park, UTIAS, the lab) closes its loops through the landmarks: two poses that see
//! the same landmark constrain their relative heading only through the sightings' positions, so a
//! relaxation of the rotations alone is the composed odometry. With each heading relaxed to a vector
//! `rᵢ = (cos θᵢ, sin θᵢ)` of ℝ², a point `z` of a pose's frame turns into the world as
//! `Rot(θᵢ) z = Z rᵢ`, `Z = [[z_x, −z_y], [z_y, z_x]]`, which is linear in `rᵢ`. Every measurement that gives
//! a point, a translation or a rotation becomes a linear residual in `(rᵢ, tᵢ, m)`:
//!
//! ```text
//! sighting of m from i at z (range-bearing: z = ρ (cos β, sin β); point):   m − tᵢ − Z rᵢ
//! relative pose (between: T = [[t_x, −t_y], [t_y, t_x]]; odometry: Δs I):   tⱼ − tᵢ − T rᵢ
//! relative rotation Δθ (between, odometry, gyro):                           rⱼ − Rot(Δθ) rᵢ
//! absolute position, heading, landmark (GPS, priors, compass):              tᵢ − p,  rᵢ − (cos θ, sin θ),  m − p
//! ```
//!
//! Range-only and bearing-only sightings give no point and are left out ([`applies`] wants every landmark
//! placed by a range-bearing or point sighting).
//!
//! **Headings.** Without absolute measurements and with one held pose (the common case), every residual
//! is homogeneous once the held pose sits at the origin: scaling all of `(r, t, m)` scales the cost, and
//! turning them all by one rotation leaves it unchanged. Holding one heading vector at unit length, as the
//! pose-graph relaxation does, lets the rest shrink towards it (every noisy translation costs less at a
//! smaller scale): measured on dlr, `|rᵢ|` fell to 0.03–0.3 and the map bent at the held pose. So the
//! headings are the cheapest direction at a fixed total length instead, `min xᵀAx` subject to
//! `Σ|rᵢ|² = n`: the generalised eigenvector of smallest eigenvalue of the normal equations `A`, found by
//! inverse iteration (`A y = M x`, `M` selecting the heading vectors, then `x = y` scaled) from the file's
//! headings, with one factorization of `A` and one solve per step, until no heading moves by more than
//! `SETTLED` (0.01 rad) or after `MAX_STEPS` (5). The answer, blind to a global rotation, is turned onto
//! the anchor's heading (the held pose, or the lab's lone pose prior). With absolute measurements (or
//! several held poses) the residuals have constants, the scale is fixed by them, and one linear solve with
//! the held poses known gives the headings.
//!
//! While `rᵢ` is unknown, a translational residual's information, given in the pose's frame, cannot be
//! turned into the world; those solves weigh it isotropically by `√det W`, the same in every frame.
//!
//! **Positions and landmarks.** The headings are projected (`θᵢ = atan2(rᵢ)`) and held, and one last
//! linear solve places every position and landmark, each information turned into the world by its
//! heading.
//!
//! The relaxation's optimum is not the problem's (its rotations may scale, its weights are approximate), so
//! it is a start, kept by [`super::auto_estimate`] only when its χ² is below the file's. Measured (DESIGN
//! 41): Victoria Park from odometry starts at χ² 1.3·10⁸ and Levenberg–Marquardt stops at 503 458, as
//! g2o's does; from the relaxation it starts at 6 611 and converges to 6 184 in 6 iterations.

use super::{
    I2, LinearLeastSquares, M2, Reuse, Term, mul, rot, scale, solve_factored, to_world, xy_block,
};
use crate::factors::{Factor, Information};
use crate::geometry::{Point2, Pose2, normalize_angle};
use crate::graph::{Problem, Values};
use crate::solve::SolveError;

/// The matrix `Z` with `Rot(θ) z = Z (cos θ, sin θ)`.
fn turning(z: [f64; 2]) -> M2 {
    [[z[0], -z[1]], [z[1], z[0]]]
}

/// A range-bearing sighting as a point of the pose's frame and that point's information: with
/// `J = ∂(x, y)/∂(ρ, β)`, `W = J⁻ᵀ Q⁻¹ J⁻¹`. `None` at zero range, where the bearing says nothing.
fn range_bearing_point(range: f64, bearing: f64, info: &Information) -> Option<([f64; 2], M2)> {
    if range.abs() < 1e-9 || !range.is_finite() {
        return None;
    }
    let (s, c) = bearing.sin_cos();
    // J = [[c, −ρ s], [s, ρ c]], J⁻¹ = [[c, s], [−s/ρ, c/ρ]].
    let j_inv = [[c, s], [-s / range, c / range]];
    let q = xy_block(info);
    let w = mul(&mul(&super::transpose(&j_inv), &q), &j_inv);
    Some(([range * c, range * s], w))
}

/// The isotropic weight of `w` that does not depend on the frame: `√det W` on the diagonal.
fn isotropic(w: &M2) -> M2 {
    let det = w[0][0] * w[1][1] - w[0][1] * w[1][0];
    scale(&I2, det.max(0.0).sqrt())
}

/// Where each variable sits among the unknowns of one solve.
struct Unknowns<'a> {
    /// Each pose's heading vector's unknown index (`None`: held at `theta`).
    heading: Vec<Option<usize>>,
    /// Each pose's position's unknown index (`None`: held at `values`).
    position: Vec<Option<usize>>,
    /// The first landmark's unknown index.
    landmark0: usize,
    theta: &'a [f64],
    values: &'a Values,
}

impl<'a> Unknowns<'a> {
    /// Headings are unknowns when `relax`, else held at `theta`; positions are unknowns except the held
    /// poses'. With an `anchor` (the spectral step) that pose alone is held, by its position only.
    fn new(
        problem: &Problem,
        values: &'a Values,
        theta: &'a [f64],
        relax: bool,
        anchor: Option<usize>,
    ) -> Self {
        let gauge = match anchor {
            Some(a) => (0..problem.num_poses()).map(|i| i == a).collect(),
            None => problem.gauge(),
        };
        let free_gauge = anchor.is_some();
        let mut n = 0;
        let mut next = || {
            n += 1;
            n - 1
        };
        let mut heading = Vec::with_capacity(gauge.len());
        let mut position = Vec::with_capacity(gauge.len());
        for &held in &gauge {
            heading.push((relax && (!held || free_gauge)).then(&mut next));
            position.push((!held).then(&mut next));
        }
        Self {
            heading,
            position,
            landmark0: n,
            theta,
            values,
        }
    }
    fn len(&self, problem: &Problem) -> usize {
        self.landmark0 + problem.num_landmarks()
    }
    fn heading(&self, i: usize) -> Term {
        match self.heading[i] {
            Some(k) => Term::Unknown(k),
            None => Term::Known([self.theta[i].cos(), self.theta[i].sin()]),
        }
    }
    fn position(&self, i: usize) -> Term {
        match self.position[i] {
            Some(k) => Term::Unknown(k),
            None => Term::Known([self.values.poses[i].x, self.values.poses[i].y]),
        }
    }
    fn landmark(&self, j: usize) -> Term {
        Term::Unknown(self.landmark0 + j)
    }
}

/// What one solve gives: every heading (projected), heading vector, position and landmark.
struct Solution {
    theta: Vec<f64>,
    r: Vec<[f64; 2]>,
    positions: Vec<[f64; 2]>,
    landmarks: Vec<[f64; 2]>,
}

/// The linear least-squares problem over every position and landmark, and every heading when `u` relaxes
/// them. `frame`: the headings that turn each translational information into the world (`None`: isotropic
/// weights). `priors`: whether pose priors count (not in the spectral step, which holds the anchor).
fn assemble(
    problem: &Problem,
    u: &Unknowns,
    frame: Option<&[f64]>,
    priors: bool,
) -> LinearLeastSquares {
    let unit = |t: f64| [t.cos(), t.sin()];
    // A weight given in pose i's frame (rotated further by `extra`), in the world.
    let weigh = |i: usize, extra: f64, w: &M2| match frame {
        Some(t) => to_world(&rot(t[i] + extra), w),
        None => isotropic(w),
    };
    let mut ls = LinearLeastSquares::new(current(problem, u));
    for f in &problem.factors {
        match f {
            Factor::Between(b) => {
                let m = b.measurement();
                let w = weigh(b.i, m.theta, &xy_block(&b.information));
                translation(&mut ls, u, (b.i, b.j), turning([m.x, m.y]), w);
                rotation(&mut ls, u, (b.i, b.j), m.theta, b.information.get(2, 2));
            }
            Factor::Odometry(o) => {
                // Thrun's motion noise is given in the world frame.
                let t = scale(&I2, o.control.ds);
                translation(&mut ls, u, (o.i, o.j), t, xy_block(&o.information));
                rotation(
                    &mut ls,
                    u,
                    (o.i, o.j),
                    o.control.dtheta,
                    o.information.get(2, 2),
                );
            }
            Factor::Gyro(g) => {
                rotation(
                    &mut ls,
                    u,
                    (g.i, g.j),
                    g.rate * g.dt,
                    g.information.get(0, 0),
                );
            }
            Factor::RangeBearing(s) => {
                let Some((z, w)) = range_bearing_point(s.range, s.bearing, &s.information) else {
                    continue;
                };
                sighting(&mut ls, u, (s.pose, s.landmark), z, weigh(s.pose, 0.0, &w));
            }
            Factor::Point(s) => {
                let z = [s.measurement.x, s.measurement.y];
                let w = weigh(s.pose, 0.0, &xy_block(&s.information));
                sighting(&mut ls, u, (s.pose, s.landmark), z, w);
            }
            Factor::Gps(g) => {
                let c = [g.measurement.x, g.measurement.y];
                ls.add(&[(u.position(g.pose), I2)], c, xy_block(&g.information));
            }
            Factor::PosePrior(p) if priors => {
                let m = &p.measurement;
                let w = to_world(&rot(m.theta), &xy_block(&p.information));
                ls.add(&[(u.position(p.pose), I2)], [m.x, m.y], w);
                let w = scale(&I2, p.information.get(2, 2));
                ls.add(&[(u.heading(p.pose), I2)], unit(m.theta), w);
            }
            Factor::Compass(c) => {
                let w = scale(&I2, c.information.get(0, 0));
                ls.add(&[(u.heading(c.pose), I2)], unit(c.measurement), w);
            }
            Factor::LandmarkPrior(p) => {
                let c = [p.measurement.x, p.measurement.y];
                ls.add(&[(u.landmark(p.landmark), I2)], c, xy_block(&p.information));
            }
            Factor::PosePrior(_) | Factor::Range(_) | Factor::Bearing(_) => {}
        }
    }
    ls
}

/// The current value of each of `u`'s unknowns (what the solve's tiny pull holds on to).
fn current(problem: &Problem, u: &Unknowns) -> Vec<[f64; 2]> {
    let values = u.values;
    let mut current = vec![[0.0; 2]; u.len(problem)];
    for (i, p) in values.poses.iter().enumerate() {
        if let Some(k) = u.heading[i] {
            current[k] = [u.theta[i].cos(), u.theta[i].sin()];
        }
        if let Some(k) = u.position[i] {
            current[k] = [p.x, p.y];
        }
    }
    for (j, m) in values.landmarks.iter().enumerate() {
        current[u.landmark0 + j] = [m.x, m.y];
    }
    current
}

/// `tⱼ − tᵢ − T rᵢ` with weight `w` (world frame).
fn translation(ls: &mut LinearLeastSquares, u: &Unknowns, (i, j): (usize, usize), t: M2, w: M2) {
    let terms = [
        (u.position(j), I2),
        (u.position(i), scale(&I2, -1.0)),
        (u.heading(i), scale(&t, -1.0)),
    ];
    ls.add(&terms, [0.0; 2], w);
}

/// `rⱼ − Rot(Δθ) rᵢ` with weight `w` on both coordinates.
fn rotation(
    ls: &mut LinearLeastSquares,
    u: &Unknowns,
    (i, j): (usize, usize),
    dtheta: f64,
    w: f64,
) {
    let terms = [
        (u.heading(j), I2),
        (u.heading(i), scale(&rot(dtheta), -1.0)),
    ];
    ls.add(&terms, [0.0; 2], scale(&I2, w));
}

/// The solution `x` of a problem over `u`, read back by variable.
fn read(u: &Unknowns, x: &[[f64; 2]]) -> Solution {
    let values = u.values;
    let unit = |t: f64| [t.cos(), t.sin()];
    let mut theta = u.theta.to_vec();
    let mut r: Vec<[f64; 2]> = theta.iter().map(|&t| unit(t)).collect();
    let mut positions = vec![[0.0; 2]; values.poses.len()];
    for (i, p) in values.poses.iter().enumerate() {
        if let Some(k) = u.heading[i] {
            r[i] = x[k];
            if x[k][0].hypot(x[k][1]) > 0.0 {
                theta[i] = x[k][1].atan2(x[k][0]);
            }
        }
        positions[i] = match u.position[i] {
            Some(k) => x[k],
            None => [p.x, p.y],
        };
    }
    Solution {
        theta,
        r,
        positions,
        landmarks: x[u.landmark0..].to_vec(),
    }
}

/// `m − tᵢ − Z rᵢ` with weight `w` (world frame).
fn sighting(ls: &mut LinearLeastSquares, u: &Unknowns, (i, m): (usize, usize), z: [f64; 2], w: M2) {
    let terms = [
        (u.landmark(m), I2),
        (u.position(i), scale(&I2, -1.0)),
        (u.heading(i), scale(&turning(z), -1.0)),
    ];
    ls.add(&terms, [0.0; 2], w);
}

/// Whether the joint relaxation places every landmark: the problem has landmarks, and each has a sighting
/// that gives a point (range-bearing or point; range-only and bearing-only ones do not).
pub fn applies(problem: &Problem) -> bool {
    let mut placed = vec![false; problem.num_landmarks()];
    for f in &problem.factors {
        let sighted = match f {
            Factor::RangeBearing(s) => s.landmark,
            Factor::Point(s) => s.landmark,
            _ => continue,
        };
        if let Some(p) = placed.get_mut(sighted) {
            *p = true;
        }
    }
    !placed.is_empty() && placed.iter().all(|&p| p)
}

/// The pose that anchors a homogeneous relaxation, and its heading: the one held pose, or the one pose
/// prior of a graph that holds none (the lab's worlds), when nothing else is absolute. Every residual is then
/// linear without a constant once that pose sits at the origin. `None`: the relaxation has constants.
fn anchor(problem: &Problem, values: &Values) -> Option<(usize, f64)> {
    let mut priors = problem.factors.iter().filter_map(|f| match f {
        Factor::PosePrior(p) => Some((p.pose, p.measurement.theta)),
        _ => None,
    });
    let absolute = problem.factors.iter().any(|f| {
        matches!(
            f,
            Factor::Gps(_) | Factor::Compass(_) | Factor::LandmarkPrior(_)
        )
    });
    let held: Vec<usize> = (problem.gauge().iter().enumerate())
        .filter_map(|(i, &h)| h.then_some(i))
        .collect();
    let prior = priors.next();
    if absolute || priors.next().is_some() {
        return None;
    }
    match (held.as_slice(), prior) {
        ([g], None) => Some((*g, values.poses[*g].theta)),
        ([], Some(p)) => Some(p),
        _ => None,
    }
}

/// The most inverse-iteration steps (measured: Victoria Park settles in 4; dlr is still turning by 0.02 rad
/// after 5, and its solve takes the same 4 iterations from the start of 10 steps, 3 ms later; from 3
/// steps it takes 5).
const MAX_STEPS: usize = 5;
/// The largest heading change (radians) of an inverse-iteration step that ends the iteration: far below
/// what Gauss–Newton's first step corrects.
const SETTLED: f64 = 1e-2;

/// Headings of a homogeneous relaxation: the least-squares direction of smallest cost at a fixed total
/// norm, by inverse iteration from the file's headings, turned onto the anchor's heading `(a, heading)`.
fn spectral_headings(
    problem: &Problem,
    values: &Values,
    file: &[f64],
    (a, heading): (usize, f64),
) -> Result<Vec<f64>, SolveError> {
    let origin = Values {
        poses: values
            .poses
            .iter()
            .map(|_| Pose2::new(0.0, 0.0, 0.0))
            .collect(),
        ..values.clone()
    };
    let u = Unknowns::new(problem, &origin, file, true, Some(a));
    let mut reuse = Reuse {
        order: Some(relaxed_order(problem, values, &u)),
        ..Reuse::default()
    };
    let base = assemble(problem, &u, None, false).factorize(&mut reuse)?;
    let mut theta = file.to_vec();
    let mut r: Vec<[f64; 2]> = file.iter().map(|t| [t.cos(), t.sin()]).collect();
    for step in 0..MAX_STEPS {
        let mut rhs = base.clone();
        for (i, g) in r.iter().enumerate() {
            if let Some(k) = u.heading[i] {
                rhs[k] = [rhs[k][0] + g[0], rhs[k][1] + g[1]];
            }
        }
        let sol = read(&u, &solve_factored(&mut reuse, &rhs)?);
        let norm = (sol.r.iter().map(|r| r[0] * r[0] + r[1] * r[1]).sum::<f64>()
            / sol.r.len() as f64)
            .sqrt();
        if !(norm > 0.0 && norm.is_finite()) {
            return Err(SolveError::LinearAlgebra(
                "chordal initialisation: the relaxation vanished".into(),
            ));
        }
        r = sol.r.iter().map(|r| [r[0] / norm, r[1] / norm]).collect();
        let change = theta
            .iter()
            .zip(&sol.theta)
            .map(|(a, b)| normalize_angle(a - b).abs())
            .fold(0.0, f64::max);
        theta = sol.theta;
        if step > 0 && change < SETTLED {
            break;
        }
    }
    // The relaxation is blind to a global rotation: turn it onto the anchor.
    let d = heading - theta[a];
    theta.iter_mut().for_each(|t| *t += d);
    Ok(theta)
}

/// An elimination order for the spectral step's unknowns `u`: the order of the last solve's (positions and
/// landmarks, computed here and so cached for it and for the solver's own system, decision 35), each
/// pose's heading vector just before its position. One AMD instead of two (measured on dlr: the relaxed
/// system's own took 4–5 ms of the start's 28).
fn relaxed_order(problem: &Problem, values: &Values, u: &Unknowns) -> Vec<u32> {
    let last = Unknowns::new(problem, values, u.theta, false, None);
    let n = last.len(problem);
    let unknown = |t: Term| match t {
        Term::Unknown(k) => Some(k),
        Term::Known(_) => None,
    };
    // The block pairs of the last solve's system: what `assemble` adds with the headings held.
    let pair = |a: Term, b: Term| unknown(a).zip(unknown(b));
    let pairs: Vec<(usize, usize)> = problem
        .factors
        .iter()
        .filter_map(|f| match f {
            Factor::Between(b) => pair(last.position(b.j), last.position(b.i)),
            Factor::Odometry(o) => pair(last.position(o.j), last.position(o.i)),
            Factor::RangeBearing(s)
                if range_bearing_point(s.range, s.bearing, &s.information).is_some() =>
            {
                pair(last.landmark(s.landmark), last.position(s.pose))
            }
            Factor::Point(s) => pair(last.landmark(s.landmark), last.position(s.pose)),
            _ => None,
        })
        .collect();
    let graph = crate::solve::ordering::BlockGraph::new(n, || pairs.iter().copied());
    let order = crate::solve::ordering::block_order_of(graph, &vec![2; n]);
    // Each unknown of the last solve is a pose's position or a landmark.
    let mut pose_of = vec![usize::MAX; n];
    for (i, k) in last.position.iter().enumerate() {
        if let Some(k) = k {
            pose_of[*k] = i;
        }
    }
    let mut expanded = Vec::with_capacity(u.len(problem));
    // A pose held in the last solve (the gauge) has only its heading here: first.
    for (i, h) in u.heading.iter().enumerate() {
        if let (Some(h), None) = (h, last.position[i]) {
            expanded.push(*h as u32);
        }
    }
    for &k in &order {
        let k = k as usize;
        match pose_of[k] {
            usize::MAX => expanded.push((u.landmark0 + k - last.landmark0) as u32),
            i => {
                expanded.extend(u.heading[i].map(|h| h as u32));
                expanded.extend(u.position[i].map(|p| p as u32));
            }
        }
    }
    expanded
}

/// The joint relaxation's estimate of every pose and landmark (module doc). Biases are kept.
pub fn joint(problem: &Problem, values: &Values) -> Result<Values, SolveError> {
    problem.validate_values(values)?;
    let file: Vec<f64> = values.poses.iter().map(|p| p.theta).collect();
    let theta = match anchor(problem, values) {
        Some(a) => spectral_headings(problem, values, &file, a)?,
        None => {
            let u = Unknowns::new(problem, values, &file, true, None);
            let x = assemble(problem, &u, None, true).solve(&mut Reuse::default())?;
            read(&u, &x).theta
        }
    };
    let theta: Vec<f64> = theta.into_iter().map(normalize_angle).collect();
    let u = Unknowns::new(problem, values, &theta, false, None);
    let x = assemble(problem, &u, Some(&theta), true).solve(&mut Reuse::default())?;
    let Solution {
        theta,
        positions,
        landmarks,
        ..
    } = read(&u, &x);
    Ok(Values {
        poses: positions
            .iter()
            .zip(&theta)
            .map(|(p, &t)| Pose2::new(p[0], p[1], t))
            .collect(),
        landmarks: landmarks.iter().map(|m| Point2::new(m[0], m[1])).collect(),
        ..values.clone()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::range_bearing::predict;
    use crate::sim::{Gps, SimOptions, World, simulate};
    use crate::solve::{self, Options};

    /// A lab world, its start destroyed: every pose but the first at the origin with a made-up heading, every landmark at the origin.
    fn destroyed(world: World, opts: &SimOptions) -> Problem {
        let mut p = simulate(world, opts).unwrap();
        for (i, q) in p.initial.poses.iter_mut().enumerate().skip(1) {
            *q = Pose2::new(0.0, 0.0, (i as f64 * 0.7).sin() * 3.0);
        }
        for m in &mut p.initial.landmarks {
            *m = Point2::new(0.0, 0.0);
        }
        p
    }

    /// Every heading within `rad` of the truth, every position and landmark within `metres`.
    fn assert_at_truth(p: &Problem, v: &Values, (rad, metres): (f64, f64)) {
        let truth = p.truth.as_ref().unwrap();
        for (i, (a, t)) in v.poses.iter().zip(&truth.poses).enumerate() {
            let t = t.unwrap();
            assert!(
                normalize_angle(a.theta - t.theta).abs() < rad,
                "pose {i}: {a:?} against {t:?}"
            );
            assert!(
                (a.x - t.x).hypot(a.y - t.y) < metres,
                "pose {i}: {a:?} against {t:?}"
            );
        }
        for (j, (m, t)) in v.landmarks.iter().zip(&truth.landmarks).enumerate() {
            let t = t.unwrap();
            assert!(
                (m.x - t.x).hypot(m.y - t.y) < metres,
                "landmark {j}: {m:?} against {t:?}"
            );
        }
    }

    /// Nearly noise-free data make every residual of the relaxation nearly zero at the truth: the spectral
    /// step (the lab's lone pose prior anchors it) and the solve with absolute fixes both find it from
    /// nothing, to 10⁻³ rad and 1 cm (measured: at most 2·10⁻⁴ rad, lab3's thousandth of its noise, and
    /// 2.9 mm, mostly the pull towards the destroyed start: 10⁻¹⁰ of the largest weight per unknown, against
    /// a prior weighing 10⁻⁴ of it).
    #[test]
    fn noise_free_landmark_worlds_are_recovered_from_nothing() {
        let quiet = SimOptions {
            noise_scale: 1e-3,
            ..SimOptions::default()
        };
        for world in World::ALL {
            let p = destroyed(world, &quiet);
            assert!(applies(&p) && anchor(&p, &p.initial).is_some());
            assert_at_truth(&p, &joint(&p, &p.initial).unwrap(), (1e-3, 1e-2));
        }
        let fixed = SimOptions {
            gps: Some(Gps {
                sigma: 1e-6,
                every: 5,
            }),
            ..quiet
        };
        let p = destroyed(World::Lab2, &fixed);
        assert!(anchor(&p, &p.initial).is_none());
        assert_at_truth(&p, &joint(&p, &p.initial).unwrap(), (1e-3, 1e-2));
    }

    /// lab3 seed 2 from its dead reckoning stops in a local minimum (χ² 322, ATE 2.3 m); from the relaxation
    /// it reaches χ² 145.5, near the world's other seeds, with the path within 0.3 m.
    #[test]
    fn the_relaxation_starts_in_the_basin_dead_reckoning_misses() {
        let p = simulate(
            World::Lab3,
            &SimOptions {
                seed: 2,
                ..SimOptions::default()
            },
        )
        .unwrap();
        let from_file = solve::solve(&p, &Options::default()).unwrap();
        let started = Problem {
            initial: joint(&p, &p.initial).unwrap(),
            ..p.clone()
        };
        assert!(p.chi2(&started.initial) < 1e-3 * p.chi2(&p.initial));
        let from_relaxation = solve::solve(&started, &Options::default()).unwrap();
        let truth = &p.truth.as_ref().unwrap().poses;
        let ate = |v: &Values| crate::eval::pose_errors(&v.poses, truth).unwrap().ate;
        let (a, b) = (
            from_file.summary.chi2_final,
            from_relaxation.summary.chi2_final,
        );
        assert!(b < 0.5 * a, "χ² {b} from the relaxation, {a} from the file");
        assert!(
            ate(&from_relaxation.values) < 0.3,
            "{}",
            ate(&from_relaxation.values)
        );
        assert!(ate(&from_file.values) > 1.0, "{}", ate(&from_file.values));
    }

    /// `W = J⁻ᵀ Q⁻¹ J⁻¹`: a small displacement `δ` of the sighted point costs what its change of range and
    /// bearing costs.
    #[test]
    fn a_range_bearing_sighting_weighs_its_point_as_its_range_and_bearing() {
        let info = Information::from_upper2([4.0, 0.5, 900.0]).unwrap();
        let (range, bearing) = (7.0, 0.8);
        let (z, w) = range_bearing_point(range, bearing, &info).unwrap();
        let x = Pose2::new(0.0, 0.0, 0.0);
        for d in [[1e-4, 0.0], [0.0, 1e-4], [7e-5, -3e-5]] {
            let (r, b) = predict(&x, &Point2::new(z[0] + d[0], z[1] + d[1]));
            let e = [r - range, b - bearing];
            let q = xy_block(&info);
            let polar =
                e[0] * (q[0][0] * e[0] + q[0][1] * e[1]) + e[1] * (q[1][0] * e[0] + q[1][1] * e[1]);
            let cart =
                d[0] * (w[0][0] * d[0] + w[0][1] * d[1]) + d[1] * (w[1][0] * d[0] + w[1][1] * d[1]);
            assert!(
                (polar - cart).abs() < 1e-4 * polar,
                "{polar} against {cart}"
            );
        }
        assert!(range_bearing_point(0.0, 0.3, &info).is_none());
    }
}
