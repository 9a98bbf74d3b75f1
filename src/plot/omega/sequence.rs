//! Ω as the robot moves: the poses in time order, the first loop closure, and the pictures of Ω (and of its
//! reduction to the poses) after each prefix of the factors.

use super::*;

/// Variables and factors in time order, the order in which the robot meets them.
///
/// Poses come by index. A landmark (or sensor bias) comes right after the first pose that observes it: its
/// first-sighting pose is the smallest, over the factors that touch it and a pose, of the largest pose index of
/// that factor; a variable that no factor links to a pose comes last. Ties go pose, bias, landmark, then by
/// index. With this order, Ω after the first `m` factors is a leading block of the final Ω: the matrix grows at
/// its bottom-right corner, and a loop closure shows as an entry far from the diagonal.
///
/// Factors enter when their last variable exists: sorted (stably, so file order breaks ties) by the largest
/// position of their variables.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeOrder {
    /// Every variable, in picture order.
    pub vars: Vec<Var>,
    /// Factor indices in the order they enter Ω.
    pub factors: Vec<usize>,
    /// Position in [`TimeOrder::vars`] of each pose, landmark and bias.
    pose_pos: Vec<usize>,
    landmark_pos: Vec<usize>,
    bias_pos: Vec<usize>,
}

impl TimeOrder {
    /// The time order of `problem`'s variables and factors (see [`TimeOrder`]).
    pub fn new(problem: &Problem) -> TimeOrder {
        let np = problem.num_poses();
        let mut first_l = vec![np; problem.num_landmarks()];
        let mut first_b = vec![np; problem.initial.biases.len()];
        for f in &problem.factors {
            let Some(t) = max_pose(f) else { continue };
            for v in f.vars() {
                match v {
                    Var::Landmark(j) => first_l[j] = first_l[j].min(t),
                    Var::Bias(k) => first_b[k] = first_b[k].min(t),
                    Var::Pose(_) => {}
                }
            }
        }
        let mut keyed: Vec<((usize, u8, usize), Var)> =
            (0..np).map(|i| ((i, 0, i), Var::Pose(i))).collect();
        keyed.extend(
            first_b
                .iter()
                .enumerate()
                .map(|(k, &t)| ((t, 1, k), Var::Bias(k))),
        );
        keyed.extend(
            first_l
                .iter()
                .enumerate()
                .map(|(j, &t)| ((t, 2, j), Var::Landmark(j))),
        );
        keyed.sort_unstable_by_key(|k| k.0);
        let vars: Vec<Var> = keyed.into_iter().map(|(_, v)| v).collect();
        let mut order = TimeOrder {
            pose_pos: vec![0; np],
            landmark_pos: vec![0; first_l.len()],
            bias_pos: vec![0; first_b.len()],
            factors: Vec::new(),
            vars,
        };
        for (p, &v) in order.vars.clone().iter().enumerate() {
            match v {
                Var::Pose(i) => order.pose_pos[i] = p,
                Var::Landmark(j) => order.landmark_pos[j] = p,
                Var::Bias(k) => order.bias_pos[k] = p,
            }
        }
        let mut factors: Vec<(usize, usize)> = problem
            .factors
            .iter()
            .enumerate()
            .map(|(k, f)| {
                (
                    f.vars()
                        .iter()
                        .map(|&v| order.position(v))
                        .max()
                        .unwrap_or(0),
                    k,
                )
            })
            .collect();
        factors.sort_by_key(|&(t, _)| t);
        order.factors = factors.into_iter().map(|(_, k)| k).collect();
        order
    }

    /// A variable's position in the picture order.
    pub fn position(&self, v: Var) -> usize {
        match v {
            Var::Pose(i) => self.pose_pos[i],
            Var::Landmark(j) => self.landmark_pos[j],
            Var::Bias(k) => self.bias_pos[k],
        }
    }
}

/// The largest pose index a factor touches.
fn max_pose(f: &Factor) -> Option<usize> {
    f.vars()
        .iter()
        .filter_map(|v| match v {
            Var::Pose(i) => Some(*i),
            _ => None,
        })
        .max()
}

/// The poses a landmark may go unseen before seeing it again counts as closing a loop (`--gap`).
pub const DEFAULT_LOOP_GAP: usize = 10;

/// The first loop closure: the position in [`TimeOrder::factors`] of the first factor that links a variable to
/// one the robot met much earlier. That is a factor that either
/// - links two poses that are not consecutive (`|i − j| > 1`: a loop-closing between factor), or
/// - sights a landmark from pose `t` when the latest earlier sighting of it was from a pose `s < t − gap` (the
///   robot left the landmark for more than `gap` poses and came back).
///
/// Sightings are taken in time order, so "earlier" is the order Ω fills in.
pub fn first_loop_closure(problem: &Problem, order: &TimeOrder, gap: usize) -> Option<usize> {
    let mut last_seen: Vec<Option<usize>> = vec![None; problem.num_landmarks()];
    for (step, &k) in order.factors.iter().enumerate() {
        let f = &problem.factors[k];
        let poses = f.vars().into_iter().filter_map(|v| match v {
            Var::Pose(i) => Some(i),
            _ => None,
        });
        let (lo, hi) = poses.fold((usize::MAX, 0), |(lo, hi), i| (lo.min(i), hi.max(i)));
        if lo != usize::MAX && hi - lo > 1 {
            return Some(step);
        }
        if lo == usize::MAX {
            continue;
        }
        for v in f.vars() {
            if let Var::Landmark(j) = v {
                if last_seen[j].is_some_and(|s| s + gap < hi) {
                    return Some(step);
                }
                last_seen[j] = Some(last_seen[j].map_or(hi, |s| s.max(hi)));
            }
        }
    }
    None
}

/// One block of a picture: its place (positions in the picture's variable order), `log10` of its Frobenius
/// norm (−∞ for a block that is structurally nonzero but numerically zero), and whether it is new since the
/// previous picture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OmegaBlock {
    /// Block row: a position in the picture's variable order.
    pub row: usize,
    /// Block column: a position in the picture's variable order.
    pub col: usize,
    /// `log10` of the block's Frobenius norm; −∞ for a structural nonzero that is numerically zero.
    pub log10_norm: f64,
    /// Whether the block is nonzero here but was zero (or absent) in the previous picture.
    pub new: bool,
}

/// One picture of `graphslam omega`.
#[derive(Debug, Clone, PartialEq)]
pub struct OmegaPicture {
    /// Short name for file names: `a-before-loop`, `b-after-loop`, `c-end`, `d-reduced`.
    pub name: &'static str,
    /// What the picture shows, for the title and the summary.
    pub caption: String,
    /// The kind of the variable at each position (the matrix is `kinds.len()` blocks square).
    pub kinds: Vec<VarKind>,
    /// How many leading variables exist at this moment (the rest are not yet in Ω).
    pub present: usize,
    /// Every nonzero block, both triangles, sorted by (row, col).
    pub blocks: Vec<OmegaBlock>,
    /// Whether there is a previous picture to compare with (otherwise no block is new).
    pub has_previous: bool,
    /// A remark drawn on the figure (e.g. why magnitudes are missing).
    pub note: Option<String>,
}

impl OmegaPicture {
    /// The matrix's size in blocks (one per variable of the order).
    pub fn size(&self) -> usize {
        self.kinds.len()
    }
    /// How many blocks are new since the previous picture.
    pub fn new_blocks(&self) -> usize {
        self.blocks.iter().filter(|b| b.new).count()
    }
    /// Nonzero blocks as a percentage of all `present²` blocks of the matrix that exists.
    pub fn fill_percent(&self) -> f64 {
        let n = self.present.max(1) as f64;
        100.0 * self.blocks.len() as f64 / (n * n)
    }
    /// One line for the terminal.
    pub fn summary(&self) -> String {
        let new = if self.has_previous {
            format!("{} new", self.new_blocks())
        } else {
            "first picture".to_string()
        };
        format!(
            "{}: {}×{} blocks ({} of {} variables present), {} nonzero blocks, fill {}, {new}",
            self.caption,
            self.present,
            self.present,
            self.present,
            self.size(),
            self.blocks.len(),
            fmt_percent(self.fill_percent()),
        )
    }
}

/// The pictures of `graphslam omega` and where the first loop closure is.
#[derive(Debug, Clone, PartialEq)]
pub struct OmegaSequence {
    /// The order shared by every picture.
    pub order: TimeOrder,
    /// Position in [`TimeOrder::factors`] of the first loop closure, if any.
    pub loop_closure: Option<usize>,
    /// The pictures, in the order they are written (`a-…` to `d-…`).
    pub pictures: Vec<OmegaPicture>,
}

/// Ω at `values` (the magnitudes need a linearization point: `graphslam omega` uses the file's estimate) (a)
/// just before and (b) just after the first loop closure ([`first_loop_closure`]), (c) with every factor, and
/// (d) the reduced pose system after the landmarks are eliminated (the Schur complement: two poses are linked
/// when they share a factor or see a common landmark). Variables are in [`TimeOrder`]; each picture marks the
/// blocks that are new since the one before ((d) against the pose part of (c): the fill-in of the reduction).
pub fn omega_sequence(
    problem: &Problem,
    values: &Values,
    gap: usize,
) -> Result<OmegaSequence, crate::solve::SolveError> {
    let order = TimeOrder::new(problem);
    let loop_closure = first_loop_closure(problem, &order, gap);
    let kinds: Vec<VarKind> = order.vars.iter().map(|v| v.kind()).collect();
    let nf = order.factors.len();
    let mut moments = vec![];
    if let Some(k) = loop_closure {
        let f = problem.describe_factor(order.factors[k]);
        moments.push((
            "a-before-loop",
            format!("(a) before the first loop closure, {k} of {nf} factors"),
            k,
        ));
        moments.push((
            "b-after-loop",
            format!("(b) with the first loop closure, {f}"),
            k + 1,
        ));
    }
    moments.push(("c-end", format!("(c) all {nf} factors"), nf));
    let mut pictures: Vec<OmegaPicture> = Vec::new();
    for (name, caption, m) in moments {
        let (blocks, present) = prefix_blocks(problem, &order, m, values)?;
        pictures.push(picture(
            name,
            caption,
            kinds.clone(),
            present,
            blocks,
            pictures.last(),
            None,
        ));
    }
    // (d): positions among the variables that stay (poses and biases).
    let kept: Vec<usize> = (0..kinds.len())
        .filter(|&p| kinds[p] != VarKind::Landmark)
        .collect();
    let mut reduced_pos = vec![usize::MAX; kinds.len()];
    for (r, &p) in kept.iter().enumerate() {
        reduced_pos[p] = r;
    }
    let end = pictures.last().expect("the end picture");
    let previous = OmegaPicture {
        kinds: kept.iter().map(|&p| kinds[p]).collect(),
        present: kept.len(),
        blocks: end
            .blocks
            .iter()
            .filter(|b| reduced_pos[b.row] != usize::MAX && reduced_pos[b.col] != usize::MAX)
            .map(|b| OmegaBlock {
                row: reduced_pos[b.row],
                col: reduced_pos[b.col],
                ..*b
            })
            .collect(),
        ..end.clone()
    };
    let (blocks, note) = reduced_blocks(problem, &order, &reduced_pos, values)?;
    pictures.push(picture(
        "d-reduced",
        "(d) the reduced pose system, landmarks eliminated".to_string(),
        previous.kinds.clone(),
        previous.present,
        blocks,
        Some(&previous),
        note,
    ));
    Ok(OmegaSequence {
        order,
        loop_closure,
        pictures,
    })
}

/// A picture from its blocks `(row, col, log10 norm)`, both triangles, marking those not in `previous`.
fn picture(
    name: &'static str,
    caption: String,
    kinds: Vec<VarKind>,
    present: usize,
    mut blocks: Vec<(usize, usize, f64)>,
    previous: Option<&OmegaPicture>,
    note: Option<String>,
) -> OmegaPicture {
    blocks.sort_unstable_by_key(|b| (b.0, b.1));
    blocks.dedup_by_key(|b| (b.0, b.1));
    let old: std::collections::HashSet<(usize, usize)> = previous
        .map(|p| p.blocks.iter().map(|b| (b.row, b.col)).collect())
        .unwrap_or_default();
    OmegaPicture {
        name,
        caption,
        kinds,
        present,
        blocks: blocks
            .into_iter()
            .map(|(row, col, log10_norm)| OmegaBlock {
                row,
                col,
                log10_norm,
                new: previous.is_some() && !old.contains(&(row, col)),
            })
            .collect(),
        has_previous: previous.is_some(),
        note,
    }
}

/// A block `(row, col, log10 ‖block‖)` before it is marked new or old.
type RawBlock = (usize, usize, f64);

fn frobenius(m: &[[f64; 3]; 3]) -> f64 {
    m.iter().flatten().map(|v| v * v).sum::<f64>().sqrt()
}

/// Ω after the first `m` factors of `order`, linearized at `values`: its blocks `(row, col, log10 ‖block‖)`
/// (both triangles, in picture positions) and how many variables exist by then.
fn prefix_blocks(
    problem: &Problem,
    order: &TimeOrder,
    m: usize,
    values: &Values,
) -> Result<(Vec<RawBlock>, usize), crate::solve::SolveError> {
    let mut sub = problem.clone();
    sub.factors = order.factors[..m]
        .iter()
        .map(|&k| problem.factors[k].clone())
        .collect();
    let sys = linearized(&sub, values)?;
    let mut present = vec![false; order.vars.len()];
    for f in &sub.factors {
        for &v in f.vars().iter() {
            present[order.position(v)] = true;
        }
    }
    let mut blocks = vec![];
    for (r, c) in sys.omega.block_pairs() {
        let (pr, pc) = (
            order.position(sys.layout.block_var[r]),
            order.position(sys.layout.block_var[c]),
        );
        if r == c && !present[pr] {
            continue;
        }
        let pair = sys.omega.pair(r, c).expect("a stored pair");
        let norm = frobenius(&sys.omega.get_block(pair)).log10();
        blocks.push((pr, pc, norm));
        if r != c {
            blocks.push((pc, pr, norm));
        }
    }
    // Time order makes the variables that exist a leading block.
    Ok((blocks, present.iter().filter(|&&p| p).count()))
}

/// The full system over every variable (none held), linearized at `values` without robust kernels.
fn linearized(
    problem: &Problem,
    values: &Values,
) -> Result<LinearSystem, crate::solve::SolveError> {
    let layout = Layout::new(problem, &[], true);
    let mut sys = LinearSystem::new(problem, layout)?;
    sys.linearize(
        problem,
        values,
        &RobustConfig::default(),
        &crate::solve::robust::FactorWeights::default(),
    );
    Ok(sys)
}

/// The reduced system's blocks in reduced positions (`reduced_pos` maps a picture position to its place among
/// the kept variables), with the solver's own reduction ([`graphslam_reduce`]). When a landmark's block is
/// singular there (e.g. seen once by bearing only), the pattern is still drawn, without magnitudes, and the
/// note says why.
fn reduced_blocks(
    problem: &Problem,
    order: &TimeOrder,
    reduced_pos: &[usize],
    values: &Values,
) -> Result<(Vec<RawBlock>, Option<String>), crate::solve::SolveError> {
    let full = linearized(problem, values)?;
    let mut red = Reduction::new(&full);
    let note = graphslam_reduce(&full, &mut red, problem)
        .err()
        .map(|e| format!("no magnitudes: {e}"));
    let mut blocks = vec![];
    for (r, c) in red.reduced.block_pairs() {
        let pos = |b: usize| reduced_pos[order.position(full.layout.block_var[b])];
        let (pr, pc) = (pos(r), pos(c));
        let norm = if note.is_some() {
            f64::NEG_INFINITY
        } else {
            frobenius(
                &red.reduced
                    .get_block(red.reduced.pair(r, c).expect("a stored pair")),
            )
            .log10()
        };
        blocks.push((pr, pc, norm));
        if r != c {
            blocks.push((pc, pr, norm));
        }
    }
    Ok((blocks, note))
}
