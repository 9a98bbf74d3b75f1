//! The front end: the sightings pose by pose, each gated against the map so far and paired with a landmark
//! (one candidate each, greedy nearest neighbour, or [`super::jcbb`] where the pose is ambiguous), or made a
//! new landmark, or left pending until the next solve. Its state, [`Front`], is shared with the incremental
//! estimate ([`super::incremental`]), which keeps the poses and marginals it gates with up to date.

use super::dense::{self, M2, M3, add2, inv2, m2_of, sandwich22, sandwich23};
use super::{
    AssocOptions, AssociationReport, Candidate, Innovation, Method, distance2, innovation, jcbb,
};
use crate::factors::{Factor, LandmarkHint, PoseHint, Var};
use crate::geometry::Point2;
use crate::graph::{Problem, Values};
use crate::sighting::Sightings;

/// The landmark a sighting implies from its pose at `values`, and that position's covariance given the
/// pose covariance `sx`.
fn new_landmark(factor: &Factor, values: &Values, sx: &M3) -> Option<(Point2, M2)> {
    let Some((_, LandmarkHint::At(p))) = factor.landmark_hint(values) else {
        return None;
    };
    let mut v = Values {
        poses: Vec::new(),
        landmarks: vec![p],
        biases: values.biases.clone(),
    };
    let pose = factor.vars()[0].index();
    v.poses = values.poses[..=pose].to_vec();
    let mut f = factor.clone();
    f.set_vars(&[pose, 0]);
    let lin = f.linearize(&v);
    let q = m2_of(&f.information().inverse());
    let jm = m2_of(&lin.jac[1]);
    // A landmark on top of the sensor has no direction: no landmark from it.
    let jmi = inv2(&jm)?;
    let inner = add2(&sandwich23(&lin.jac[0], sx), &q);
    let jmi3 = [
        [jmi[0][0], jmi[0][1], 0.0],
        [jmi[1][0], jmi[1][1], 0.0],
        [0.0; 3],
    ];
    let c = sandwich22(&jmi3, &inner);
    c.iter().flatten().all(|v| v.is_finite()).then_some((p, c))
}

/// The running state of the front end.
pub(super) struct Front<'a> {
    pub(super) base: &'a Problem,
    pub(super) sightings: &'a Sightings,
    pub(super) opts: &'a AssocOptions,
    pub(super) values: Values,
    pub(super) landmark_cov: Vec<M2>,
    pub(super) last_seen: Vec<usize>,
    /// Landmark of each sighting (by input index), once associated.
    pub(super) assign: Vec<Option<usize>>,
    /// Covariance of the current pose.
    pub(super) pose_cov: M3,
    /// The relative-pose factor between each pose and the one before (index into `base.factors`).
    pub(super) link: Vec<Option<usize>>,
    /// Base factors in order of their latest pose.
    pub(super) by_pose: Vec<(usize, usize)>,
    /// Sightings between the gates, waiting for the next solve.
    pub(super) pending: Vec<usize>,
    /// Landmarks seen from each pose.
    pub(super) at_pose: Vec<Vec<usize>>,
    pub(super) report: AssociationReport,
}

impl<'a> Front<'a> {
    fn new(base: &'a Problem, sightings: &'a Sightings, opts: &'a AssocOptions) -> Self {
        let n = base.num_poses();
        let mut link = vec![None; n];
        let mut by_pose = Vec::with_capacity(base.factors.len());
        for (k, f) in base.factors.iter().enumerate() {
            if let PoseHint::Link(a, b) = f.pose_hint()
                && a.max(b) == a.min(b) + 1
                && f.information().dim == 3
                && link[a.max(b)].is_none()
            {
                link[a.max(b)] = Some(k);
            }
            let latest = f
                .vars()
                .iter()
                .filter_map(|v| match v {
                    Var::Pose(i) => Some(*i),
                    _ => None,
                })
                .max()
                .unwrap_or(0);
            by_pose.push((latest, k));
        }
        by_pose.sort_unstable();
        let mut values = base.initial.clone();
        values.landmarks.clear();
        Self {
            base,
            sightings,
            opts,
            values,
            landmark_cov: Vec::new(),
            last_seen: Vec::new(),
            assign: vec![None; sightings.list.len()],
            pose_cov: [[0.0; 3]; 3],
            link,
            by_pose,
            pending: Vec::new(),
            at_pose: vec![Vec::new(); n],
            report: AssociationReport::default(),
        }
    }

    /// Candidates of sighting `i` (at the current estimate): every landmark within the gate, nearest first.
    /// Also the distance to the nearest landmark, within the gate or not. Landmarks already seen from the
    /// sighting's pose are left out.
    fn candidates(&self, i: usize, gate: f64, sx: &M3) -> (Vec<(Candidate, Innovation)>, f64) {
        let f = &self.sightings.list[i].factor;
        let seen = &self.at_pose[self.sightings.list[i].pose()];
        let mut nearest = f64::INFINITY;
        let mut out: Vec<(Candidate, Innovation)> = (0..self.values.landmarks.len())
            .filter(|j| !seen.contains(j))
            .filter_map(|j| {
                let inn = innovation(f, j, &self.values, &self.landmark_cov[j]);
                let d2 = distance2(&inn, sx);
                nearest = nearest.min(d2);
                (d2 <= gate).then_some((Candidate { landmark: j, d2 }, inn))
            })
            .collect();
        out.sort_by(|a, b| {
            a.0.d2
                .total_cmp(&b.0.d2)
                .then(a.0.landmark.cmp(&b.0.landmark))
        });
        (out, nearest)
    }

    /// A new landmark for sighting `i` from its pose at the estimate, with pose covariance `sx`.
    fn create(&mut self, i: usize, sx: &M3) -> Option<usize> {
        let t = self.sightings.list[i].pose();
        let f = &self.sightings.list[i].factor;
        let (at, cov) = new_landmark(f, &self.values, sx)?;
        self.values.landmarks.push(at);
        self.landmark_cov.push(cov);
        self.last_seen.push(t);
        self.report.landmarks_created += 1;
        Some(self.values.landmarks.len() - 1)
    }

    fn give(&mut self, i: usize, j: usize) {
        self.assign[i] = Some(j);
        self.at_pose[self.sightings.list[i].pose()].push(j);
    }

    /// Retry the pending sightings with the marginals of their poses (`pose_cov(i)`); `last`: nothing
    /// waits any longer (the nearest landmark within the outer gate, else a new one).
    pub(super) fn retry_pending(&mut self, pose_cov: impl Fn(usize) -> Option<M3>, last: bool) {
        let gate = dense::chi2_quantile(2, self.opts.gate);
        let outer = dense::chi2_quantile(2, self.opts.new_landmark_gate);
        let pending = std::mem::take(&mut self.pending);
        for i in pending {
            let t = self.sightings.list[i].pose();
            let Some(sx) = pose_cov(t) else {
                self.pending.push(i);
                continue;
            };
            let (cands, nearest) = self.candidates(i, if last { outer } else { gate }, &sx);
            if let Some((c, _)) = cands.first() {
                self.give(i, c.landmark);
            } else if nearest > outer || last {
                if let Some(j) = self.create(i, &sx) {
                    self.give(i, j);
                }
            } else {
                self.pending.push(i);
            }
        }
    }

    /// Associate the sightings `group` (all of pose `t`); returns whether a loop was closed.
    fn process(&mut self, t: usize, group: &[usize]) -> bool {
        let gate = dense::chi2_quantile(2, self.opts.gate);
        let outer = dense::chi2_quantile(2, self.opts.new_landmark_gate);
        let sx = self.pose_cov;
        let (cands, nearest): (Vec<Vec<(Candidate, Innovation)>>, Vec<f64>) =
            group.iter().map(|&i| self.candidates(i, gate, &sx)).unzip();
        let mut shared = std::collections::HashMap::new();
        for c in cands.iter().flatten() {
            *shared.entry(c.0.landmark).or_insert(0usize) += 1;
        }
        let ambiguous = cands.iter().any(|c| c.len() > 1) || shared.values().any(|&n| n > 1);
        let pairs: Vec<Option<usize>> = if ambiguous && self.opts.method == Method::Jcbb {
            self.report.jcbb_poses += 1;
            let joint = jcbb::Problem {
                candidates: &cands,
                pose_cov: &self.pose_cov,
                confidence: self.opts.joint_gate,
                max_nodes: self.opts.jcbb_max_nodes,
            };
            joint.solve()
        } else {
            greedy(&cands)
        };
        // Correct the pose with the sightings just paired, then place the new landmarks from it.
        let matched: Vec<(usize, usize)> = group
            .iter()
            .zip(&pairs)
            .filter_map(|(&i, p)| p.map(|j| (i, j)))
            .collect();
        self.update_pose(t, &matched);
        let mut closed = false;
        let pose_spread = sx[0][0] + sx[1][1];
        for (k, (&i, p)) in group.iter().zip(&pairs).enumerate() {
            let j = match p {
                Some(j) => *j,
                None if nearest[k] <= outer => {
                    self.pending.push(i);
                    self.report.pending += 1;
                    continue;
                }
                None => {
                    let sxu = self.pose_cov;
                    // A sighting that places no landmark (zero range): nothing to learn from it.
                    let Some(j) = self.create(i, &sxu) else {
                        continue;
                    };
                    j
                }
            };
            // A loop closure: a landmark unseen for a while and much better known than the pose.
            let c = &self.landmark_cov[j];
            if t > self.last_seen[j] + self.opts.loop_gap && pose_spread > 4.0 * (c[0][0] + c[1][1])
            {
                closed = true;
            }
            self.last_seen[j] = self.last_seen[j].max(t);
            self.give(i, j);
        }
        closed
    }
}

/// Pairs taken greedily by increasing distance, each sighting and landmark once.
fn greedy(cands: &[Vec<(Candidate, Innovation)>]) -> Vec<Option<usize>> {
    let mut all: Vec<(f64, usize, usize)> = cands
        .iter()
        .enumerate()
        .flat_map(|(i, c)| c.iter().map(move |(c, _)| (c.d2, i, c.landmark)))
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut out = vec![None; cands.len()];
    let mut used = std::collections::HashSet::new();
    for (_, i, j) in all {
        if out[i].is_none() && !used.contains(&j) {
            out[i] = Some(j);
            used.insert(j);
        }
    }
    out
}

/// The front end: the sightings pose by pose, each gated against the map so far, with a solve after a
/// loop closure or every `opts.solve_every` poses with sightings, and one of everything at the end for
/// what still waits.
pub(super) fn front_end<'a>(
    base: &'a Problem,
    sightings: &'a Sightings,
    opts: &'a AssocOptions,
) -> Front<'a> {
    let mut front = Front::new(base, sightings, opts);
    front.report.method = opts.method.name().into();
    front.report.gate = opts.gate;
    front.report.joint_gate = opts.joint_gate;
    front.report.merge_threshold = opts.merge_threshold;
    front.report.sightings = sightings.list.len();
    let mut order: Vec<usize> = (0..sightings.list.len()).collect();
    order.sort_by_key(|&i| (sightings.list[i].pose(), i));
    let mut next = 0;
    // Poses with sightings since the last solve.
    let mut since = 0;
    for t in 0..base.num_poses() {
        if t > 0 {
            front.advance(t);
        }
        let start = next;
        while next < order.len() && sightings.list[order[next]].pose() == t {
            next += 1;
        }
        if start == next {
            continue;
        }
        let closed = front.process(t, &order[start..next]);
        since += 1;
        front.report.loop_closures += usize::from(closed);
        if closed || since >= opts.solve_every {
            front.resolve(t, false);
            since = 0;
        }
    }
    // What still waits is decided at a solve of everything.
    if !front.pending.is_empty() {
        front.resolve(base.num_poses() - 1, true);
    }
    front
}
