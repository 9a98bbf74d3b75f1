//! The problem as a picture (`graphslam graph`): a factor graph, a Bayesian network or a Markov random field,
//! written as Graphviz DOT ([`write_dot`]) or drawn to PNG/SVG without Graphviz ([`graph_figure`]).
//!
//! - **Factor graph**: every variable a circle (`x0, x1, …` poses, `l0, l1, …` landmarks, `b0, …` biases),
//!   every factor a small square coloured by its kind, joined to each of its variables (edges = Σ arity).
//! - **Bayesian network** (the generative model): each pose hangs off the one before by a motion arrow
//!   `x_{t−1} → x_t` (the first odometry or between factor of each consecutive pair); every other measurement
//!   is a node `z` with an arrow from each variable that generates it (pose, landmark, bias); a prior is a root
//!   node with one arrow into its variable.
//! - **Markov random field**: variables only, one undirected edge per pair of variables that share a factor
//!   (coloured by the kind of the first such factor); unary factors draw no edge.
//!
//! Layout: every representation uses the same map layout, each variable at its position in the estimate
//! (poses and landmarks where the robot believes they are), each factor or measurement node at the centroid of
//! its variables (a unary one just off its variable), followed by a few rounds of pairwise repulsion with a pull
//! back to the map position, so that nodes do not overlap yet stay where the map puts them. Why not a layered
//! (time left to right) layout for the Bayesian network: lab1 has 159 time steps, which leaves 5 px per step on
//! a 1000 px figure, and a landmark seen on both sides of a loop would draw its arrows across the whole page;
//! on the map those arrows are as short as the sensor's range, and the three representations can be compared
//! node for node. The DOT file carries the same positions (`pos`, in points): `neato -n2` keeps them, `dot`
//! or `sfdp` lay the graph out their own way.
//!
//! Labels are placed greedily (landmarks first, then poses in time order) beside their node, and a label that
//! would cover another label or a variable is left out, so dense stretches show every few poses' names.
//!
//! `--poses A..B` restricts the picture to a window: poses A to B−1 (`A..=B` includes B), the landmarks and
//! biases they are linked to, and the factors among these variables.

use super::*;
use crate::factors::{FactorKind, Var};
use crate::graph::{Problem, Values};
use std::collections::BTreeMap;

/// Which picture of the problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Representation {
    /// Variables and factors as two kinds of node, each factor joined to its variables.
    FactorGraph,
    /// The generative model: motion arrows between consecutive poses, a measurement node per other factor.
    BayesNet,
    /// Variables only, an undirected edge per pair that shares a factor.
    Mrf,
}

impl Representation {
    /// The representation's name in the figure's title, e.g. `factor graph`.
    pub fn title(self) -> &'static str {
        match self {
            Representation::FactorGraph => "factor graph",
            Representation::BayesNet => "Bayesian network",
            Representation::Mrf => "Markov random field",
        }
    }
}

/// What a node stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeKind {
    /// A pose variable `xᵢ`.
    Pose,
    /// A landmark variable `lⱼ`.
    Landmark,
    /// A bias variable `bₖ`.
    Bias,
    /// A factor (factor graph).
    Factor(FactorKind),
    /// A measurement `z` (Bayesian network).
    Measurement(FactorKind),
    /// A prior, the root of an arrow (Bayesian network).
    Prior(FactorKind),
}

impl NodeKind {
    fn is_variable(self) -> bool {
        matches!(self, NodeKind::Pose | NodeKind::Landmark | NodeKind::Bias)
    }
    /// Radius in pixels on the figure.
    fn radius(self) -> f64 {
        match self {
            NodeKind::Pose | NodeKind::Bias => 7.0,
            NodeKind::Landmark => 9.0,
            NodeKind::Factor(_) => 4.5,
            NodeKind::Measurement(_) | NodeKind::Prior(_) => 4.0,
        }
    }
}

/// One node of a [`GraphDrawing`]: a variable, factor, measurement or prior.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphNode {
    /// DOT id: `x3`, `l2`, `b0`, `f17` (factor 17 of the file), `z17`, `p0`.
    pub id: String,
    /// Text drawn beside a variable (empty for factor, measurement and prior nodes).
    pub label: String,
    /// What the node stands for (its shape and colour).
    pub kind: NodeKind,
    /// Where the map puts it (metres); unused for an attached node.
    anchor: (f64, f64),
    /// A unary factor's or prior's variable node, which it is drawn next to.
    attached: Option<usize>,
}

/// One edge of a [`GraphDrawing`], between two nodes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraphEdge {
    /// Index of the edge's first node (the arrow's tail) in [`GraphDrawing::nodes`].
    pub from: usize,
    /// Index of the edge's second node (the arrow's head) in [`GraphDrawing::nodes`].
    pub to: usize,
    /// The factor kind it stands for (its colour).
    pub kind: FactorKind,
}

/// A representation of (a window of) a problem, ready to write or draw.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphDrawing {
    /// Which picture this is.
    pub representation: Representation,
    /// The figure's title: the problem's name, the representation, the counts and the pose window.
    pub title: String,
    /// The nodes; edges refer to them by index.
    pub nodes: Vec<GraphNode>,
    /// The edges, in the order they are drawn.
    pub edges: Vec<GraphEdge>,
    /// Arrows (Bayesian network) or lines.
    pub directed: bool,
    /// Number of variables in the window.
    pub variables: usize,
    /// Number of factors in the window.
    pub factors: usize,
}

/// Build `representation` of `problem` at `values` (the layout's map), over poses `window` (all when `None`).
/// A window that is empty or runs past the last pose is an [`PlotError::InvalidInput`].
pub fn graph_drawing(
    problem: &Problem,
    values: &Values,
    representation: Representation,
    window: Option<std::ops::Range<usize>>,
) -> Result<GraphDrawing, PlotError> {
    let np = problem.num_poses();
    if let Some(w) = &window
        && (w.start >= w.end || w.end > np)
    {
        return Err(PlotError::InvalidInput(format!(
            "the pose window {}..{} is empty or outside the problem's poses 0..{np}",
            w.start, w.end
        )));
    }
    let (vars, factors) = select(problem, window.clone());
    let mut g = Builder::new(problem, values, &vars);
    match representation {
        Representation::FactorGraph => g.factor_graph(problem, &factors),
        Representation::BayesNet => g.bayes_net(problem, &factors),
        Representation::Mrf => g.mrf(problem, &factors),
    }
    let name = if problem.name.is_empty() {
        "graph"
    } else {
        &problem.name
    };
    let part = match &window {
        Some(w) => format!(", poses {}–{}", w.start, w.end - 1),
        None => String::new(),
    };
    Ok(GraphDrawing {
        representation,
        title: format!(
            "{name}: {} ({} variables, {} factors{part})",
            representation.title(),
            vars.len(),
            factors.len()
        ),
        nodes: g.nodes,
        edges: g.edges,
        directed: representation == Representation::BayesNet,
        variables: vars.len(),
        factors: factors.len(),
    })
}

/// The variables (poses, biases, landmarks) and factors of a window: its poses, the other variables a factor
/// links to one of them, and the factors all of whose variables are among these.
fn select(problem: &Problem, window: Option<std::ops::Range<usize>>) -> (Vec<Var>, Vec<usize>) {
    let Some(w) = window else {
        let mut vars: Vec<Var> = (0..problem.num_poses()).map(Var::Pose).collect();
        vars.extend((0..problem.initial.biases.len()).map(Var::Bias));
        vars.extend((0..problem.num_landmarks()).map(Var::Landmark));
        return (vars, (0..problem.factors.len()).collect());
    };
    let in_window = |v: &Var| matches!(v, Var::Pose(i) if w.contains(i));
    let mut others = std::collections::BTreeSet::new();
    for f in &problem.factors {
        if f.vars().iter().any(in_window) {
            others.extend(
                f.vars()
                    .iter()
                    .filter(|v| !matches!(v, Var::Pose(_)))
                    .copied(),
            );
        }
    }
    let keep = |v: &Var| in_window(v) || others.contains(v);
    let factors = (0..problem.factors.len())
        .filter(|&k| problem.factors[k].vars().iter().all(keep))
        .collect();
    let mut vars: Vec<Var> = w.clone().map(Var::Pose).collect();
    let (biases, landmarks): (Vec<Var>, Vec<Var>) =
        others.into_iter().partition(|v| matches!(v, Var::Bias(_)));
    vars.extend(biases);
    vars.extend(landmarks);
    (vars, factors)
}

struct Builder {
    nodes: Vec<GraphNode>,
    edges: Vec<GraphEdge>,
    /// Node of each variable.
    node_of: BTreeMap<Var, usize>,
}

impl Builder {
    fn new(problem: &Problem, values: &Values, vars: &[Var]) -> Builder {
        let mut b = Builder {
            nodes: vec![],
            edges: vec![],
            node_of: BTreeMap::new(),
        };
        for &v in vars {
            let (id, kind, anchor) = match v {
                Var::Pose(i) => (
                    format!("x{i}"),
                    NodeKind::Pose,
                    (values.poses[i].x, values.poses[i].y),
                ),
                Var::Landmark(j) => (
                    format!("l{j}"),
                    NodeKind::Landmark,
                    (values.landmarks[j].x, values.landmarks[j].y),
                ),
                Var::Bias(k) => (
                    format!("b{k}"),
                    NodeKind::Bias,
                    bias_anchor(problem, values, k),
                ),
            };
            b.node_of.insert(v, b.nodes.len());
            b.nodes.push(GraphNode {
                label: id.clone(),
                id,
                kind,
                anchor,
                attached: None,
            });
        }
        b
    }

    /// A factor-like node at the centroid of `vars`' nodes (attached to the variable when unary).
    fn add_node(&mut self, id: String, kind: NodeKind, vars: &[usize]) -> usize {
        let n = vars.len().max(1) as f64;
        let anchor = vars.iter().fold((0.0, 0.0), |(x, y), &v| {
            (
                x + self.nodes[v].anchor.0 / n,
                y + self.nodes[v].anchor.1 / n,
            )
        });
        let attached = (vars.len() == 1).then(|| vars[0]);
        self.nodes.push(GraphNode {
            id,
            label: String::new(),
            kind,
            anchor,
            attached,
        });
        self.nodes.len() - 1
    }

    fn var_nodes(&self, problem: &Problem, k: usize) -> Vec<usize> {
        problem.factors[k]
            .vars()
            .iter()
            .map(|v| self.node_of[v])
            .collect()
    }

    fn factor_graph(&mut self, problem: &Problem, factors: &[usize]) {
        for &k in factors {
            let kind = problem.factors[k].kind();
            let vars = self.var_nodes(problem, k);
            let f = self.add_node(format!("f{k}"), NodeKind::Factor(kind), &vars);
            self.edges.extend(vars.iter().map(|&v| GraphEdge {
                from: v,
                to: f,
                kind,
            }));
        }
    }

    fn mrf(&mut self, problem: &Problem, factors: &[usize]) {
        let mut pairs: BTreeMap<(usize, usize), FactorKind> = BTreeMap::new();
        for &k in factors {
            let vars = self.var_nodes(problem, k);
            for (a, &u) in vars.iter().enumerate() {
                for &v in &vars[a + 1..] {
                    pairs
                        .entry((u.min(v), u.max(v)))
                        .or_insert(problem.factors[k].kind());
                }
            }
        }
        self.edges.extend(
            pairs
                .into_iter()
                .map(|((from, to), kind)| GraphEdge { from, to, kind }),
        );
    }

    fn bayes_net(&mut self, problem: &Problem, factors: &[usize]) {
        let mut chained = std::collections::BTreeSet::new();
        for &k in factors {
            let f = &problem.factors[k];
            let kind = f.kind();
            let vars = self.var_nodes(problem, k);
            if let Some((a, b)) = motion_pair(f)
                && chained.insert((a, b))
            {
                let (from, to) = (self.node_of[&Var::Pose(a)], self.node_of[&Var::Pose(b)]);
                self.edges.push(GraphEdge { from, to, kind });
                continue;
            }
            if matches!(kind, FactorKind::PosePrior | FactorKind::LandmarkPrior) {
                let p = self.add_node(format!("p{k}"), NodeKind::Prior(kind), &vars);
                self.edges.push(GraphEdge {
                    from: p,
                    to: vars[0],
                    kind,
                });
            } else {
                let z = self.add_node(format!("z{k}"), NodeKind::Measurement(kind), &vars);
                self.edges.extend(vars.iter().map(|&v| GraphEdge {
                    from: v,
                    to: z,
                    kind,
                }));
            }
        }
    }
}

/// The consecutive poses `(t − 1, t)` of a motion factor (odometry, or a between factor of consecutive poses).
fn motion_pair(f: &crate::factors::Factor) -> Option<(usize, usize)> {
    if !matches!(f.kind(), FactorKind::Odometry | FactorKind::Between) {
        return None;
    }
    match *f.vars() {
        [Var::Pose(a), Var::Pose(b)] if a.abs_diff(b) == 1 => Some((a.min(b), a.max(b))),
        _ => None,
    }
}

/// A bias has no place on the map: draw it at the mean position of the variables it shares factors with.
fn bias_anchor(problem: &Problem, values: &Values, k: usize) -> (f64, f64) {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
    for f in problem
        .factors
        .iter()
        .filter(|f| f.vars().contains(&Var::Bias(k)))
    {
        for v in f.vars() {
            let p = match v {
                Var::Pose(i) => (values.poses[i].x, values.poses[i].y),
                Var::Landmark(j) => (values.landmarks[j].x, values.landmarks[j].y),
                Var::Bias(_) => continue,
            };
            (sx, sy, n) = (sx + p.0, sy + p.1, n + 1.0);
        }
    }
    if n > 0.0 {
        (sx / n, sy / n)
    } else {
        (0.0, 0.0)
    }
}

/// Colour of a factor kind (Okabe–Ito first, then darker tones).
fn kind_color(kind: FactorKind) -> RGBColor {
    match kind {
        FactorKind::Between => BLUE_OI,
        FactorKind::Odometry => RGBColor(86, 180, 233),
        FactorKind::Point => VERMILLION,
        FactorKind::RangeBearing => ORANGE_OI,
        FactorKind::PosePrior => RGBColor(0, 0, 0),
        FactorKind::LandmarkPrior => RGBColor(110, 110, 110),
        FactorKind::Gps => GREEN_OI,
        FactorKind::Compass => PURPLE_OI,
        FactorKind::Gyro => RGBColor(170, 150, 0),
        FactorKind::Range => RGBColor(140, 80, 40),
        FactorKind::Bearing => RGBColor(0, 120, 120),
    }
}

const POSE_COLOR: RGBColor = RGBColor(40, 60, 140);
const LANDMARK_COLOR: RGBColor = RGBColor(120, 40, 110);

fn hex(c: RGBColor) -> String {
    format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)
}

// ---------------------------------------------------------------------------------------------------------
// Layout.

/// Pixel positions of every node in a `w × h` area: [`anchors`], then repulsion.
fn layout(nodes: &[GraphNode], size: (f64, f64)) -> Vec<(f64, f64)> {
    repel(nodes, &anchors(nodes, size), size)
}

/// Where the map puts each node in a `w × h` area (fitted with equal aspect), attached nodes beside their
/// variable.
fn anchors(nodes: &[GraphNode], (w, h): (f64, f64)) -> Vec<(f64, f64)> {
    const MARGIN: f64 = 30.0;
    let vars = nodes.iter().filter(|n| n.attached.is_none());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for n in vars {
        let (x, y) = n.anchor;
        if x.is_finite() && y.is_finite() {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let span = (x1 - x0).max(y1 - y0).max(1e-9);
    let scale = ((w - 2.0 * MARGIN) / (x1 - x0).max(span * 1e-3))
        .min((h - 2.0 * MARGIN) / (y1 - y0).max(span * 1e-3));
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let to_px = |(x, y): (f64, f64)| {
        let (x, y) = if x.is_finite() && y.is_finite() {
            (x, y)
        } else {
            (cx, cy)
        };
        (w / 2.0 + (x - cx) * scale, h / 2.0 - (y - cy) * scale)
    };
    let mut unary_count = vec![0usize; nodes.len()];
    let mut anchors: Vec<(f64, f64)> = nodes.iter().map(|n| to_px(n.anchor)).collect();
    for (i, n) in nodes.iter().enumerate() {
        if let Some(v) = n.attached {
            // Unary nodes fan out above-left of their variable.
            let a = (135.0 + 40.0 * unary_count[v] as f64).to_radians();
            unary_count[v] += 1;
            let r = nodes[v].kind.radius() + 9.0;
            anchors[i] = (anchors[v].0 + r * a.cos(), anchors[v].1 - r * a.sin());
        }
    }
    anchors
}

/// Rounds of pairwise push-apart (nodes closer than their radii plus a gap), each followed by a pull of a tenth
/// of the way back to the anchor; neighbours are found on a grid, so a round is linear in the node count.
fn repel(nodes: &[GraphNode], anchors: &[(f64, f64)], (w, h): (f64, f64)) -> Vec<(f64, f64)> {
    const GAP: f64 = 2.0;
    const ROUNDS: usize = 40;
    let cell = 2.0 * NodeKind::Landmark.radius() + GAP;
    let mut pos = anchors.to_vec();
    for _ in 0..ROUNDS {
        let mut grid: std::collections::HashMap<(i64, i64), Vec<usize>> = Default::default();
        for (i, p) in pos.iter().enumerate() {
            grid.entry(((p.0 / cell).floor() as i64, (p.1 / cell).floor() as i64))
                .or_default()
                .push(i);
        }
        let mut push = vec![(0.0, 0.0); pos.len()];
        for (&(gx, gy), members) in &grid {
            for dx in -1..=1 {
                for dy in -1..=1 {
                    let Some(other) = grid.get(&(gx + dx, gy + dy)) else {
                        continue;
                    };
                    for &i in members {
                        for &j in other.iter().filter(|&&j| j > i) {
                            let min = nodes[i].kind.radius() + nodes[j].kind.radius() + GAP;
                            let (ddx, ddy) = (pos[j].0 - pos[i].0, pos[j].1 - pos[i].1);
                            let d = (ddx * ddx + ddy * ddy).sqrt();
                            if d >= min {
                                continue;
                            }
                            // Coincident nodes separate along a direction fixed by their indices.
                            let (ux, uy) = if d > 1e-9 {
                                (ddx / d, ddy / d)
                            } else {
                                let a = (i * 7919 + j) as f64;
                                (a.cos(), a.sin())
                            };
                            let s = (min - d) / 2.0;
                            push[i] = (push[i].0 - ux * s, push[i].1 - uy * s);
                            push[j] = (push[j].0 + ux * s, push[j].1 + uy * s);
                        }
                    }
                }
            }
        }
        for ((p, d), a) in pos.iter_mut().zip(&push).zip(anchors) {
            p.0 = (p.0 + d.0 + 0.1 * (a.0 - p.0)).clamp(4.0, w - 4.0);
            p.1 = (p.1 + d.1 + 0.1 * (a.1 - p.1)).clamp(4.0, h - 4.0);
        }
    }
    pos
}

/// A label's box: (x0, y0, x1, y1) in pixels.
type LabelBox = (f64, f64, f64, f64);

/// Greedy label placement: landmarks first, then the other variables in order; each label tries right, above,
/// left and below its node and is kept at the first place inside the area that covers no kept label and no
/// other variable.
fn place_labels(nodes: &[GraphNode], pos: &[(f64, f64)]) -> Vec<(usize, LabelBox)> {
    let size = LABEL_SIZE as f64 * 0.8;
    let mut order: Vec<usize> = (0..nodes.len())
        .filter(|&i| nodes[i].kind.is_variable())
        .collect();
    order.sort_by_key(|&i| (nodes[i].kind != NodeKind::Landmark, i));
    let vars = order.clone();
    let mut placed: Vec<(usize, LabelBox)> = vec![];
    let overlaps = |a: &LabelBox, b: &LabelBox| a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3;
    for i in order {
        let (x, y) = pos[i];
        let r = nodes[i].kind.radius() + 3.0;
        let w = 0.58 * size * nodes[i].label.chars().count() as f64;
        let candidates = [
            (x + r, y - size / 2.0),
            (x - w / 2.0, y - r - size),
            (x - r - w, y - size / 2.0),
            (x - w / 2.0, y + r),
        ];
        let (aw, ah) = plot_size();
        let free = |b: &LabelBox| {
            b.0 >= 0.0
                && b.1 >= 0.0
                && b.2 <= aw
                && b.3 <= ah
                && placed.iter().all(|(_, p)| !overlaps(b, p))
                && vars.iter().all(|&j| {
                    let (px, py) = pos[j];
                    let rj = nodes[j].kind.radius();
                    j == i || !overlaps(b, &(px - rj, py - rj, px + rj, py + rj))
                })
        };
        if let Some(b) = candidates
            .iter()
            .map(|&(bx, by)| (bx, by, bx + w, by + size))
            .find(free)
        {
            placed.push((i, b));
        }
    }
    placed
}

// ---------------------------------------------------------------------------------------------------------
// Output.

/// Write the drawing as Graphviz DOT: `graph` (lines) or `digraph` (arrows), one line per node and per edge,
/// node positions in points from this module's layout.
pub fn write_dot(d: &GraphDrawing, path: &Path) -> std::io::Result<()> {
    let pos = layout(&d.nodes, plot_size());
    let text = dot_text(d, &pos);
    crate::output::write_file(path, |w| std::io::Write::write_all(w, text.as_bytes()))
}

fn dot_text(d: &GraphDrawing, pos: &[(f64, f64)]) -> String {
    use std::fmt::Write as _;
    let (keyword, arrow) = if d.directed {
        ("digraph", "->")
    } else {
        ("graph", "--")
    };
    let h = plot_size().1;
    let mut s = String::new();
    let _ = writeln!(s, "// {}", d.title);
    let _ = writeln!(
        s,
        "// pos is the map layout in points: `neato -n2 -Tsvg` keeps it; `dot` or `sfdp` lay it out anew."
    );
    let _ = writeln!(s, "{keyword} \"{}\" {{", d.representation.title());
    let _ = writeln!(s, "  node [fontname=\"sans-serif\", fontsize=10];");
    for (n, p) in d.nodes.iter().zip(pos) {
        let at = format!("pos=\"{:.1},{:.1}\"", p.0, h - p.1);
        let attrs = match n.kind {
            NodeKind::Pose | NodeKind::Bias => format!(
                "label=\"{}\", shape=circle, color=\"{}\"",
                n.label,
                hex(POSE_COLOR)
            ),
            NodeKind::Landmark => {
                format!(
                    "label=\"{}\", shape=doublecircle, color=\"{}\"",
                    n.label,
                    hex(LANDMARK_COLOR)
                )
            }
            NodeKind::Factor(k) => format!(
                "label=\"\", shape=square, width=0.12, style=filled, fillcolor=\"{}\", tooltip=\"{}\"",
                hex(kind_color(k)),
                k.name()
            ),
            NodeKind::Measurement(k) => format!(
                "label=\"z\", shape=circle, width=0.2, style=filled, fillcolor=\"{}\", tooltip=\"{}\"",
                hex(kind_color(k)),
                k.name()
            ),
            NodeKind::Prior(k) => format!("label=\"\", shape=point, tooltip=\"{}\"", k.name()),
        };
        let _ = writeln!(s, "  {} [{attrs}, {at}];", n.id);
    }
    for e in &d.edges {
        let _ = writeln!(
            s,
            "  {} {arrow} {} [color=\"{}\"];",
            d.nodes[e.from].id,
            d.nodes[e.to].id,
            hex(kind_color(e.kind))
        );
    }
    s.push_str("}\n");
    s
}

/// The drawing area's size: the figure less the title strip and the legend strip.
fn plot_size() -> (f64, f64) {
    (
        (FIGURE_SIZE.0 - LEGEND_W) as f64,
        (FIGURE_SIZE.1 - TITLE_STRIP) as f64,
    )
}

const LEGEND_W: u32 = 250;

/// Draw the drawing to `path` (`.png` or `.svg`).
pub fn graph_figure(d: &GraphDrawing, path: &Path) -> Result<(), PlotError> {
    render(&GraphFigure { d }, path)
}

struct GraphFigure<'a> {
    d: &'a GraphDrawing,
}

impl Figure for GraphFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let d = self.d;
        let body = titled_body(root, &d.title)?;
        let (area, side) = body.split_horizontally(FIGURE_SIZE.0 - LEGEND_W);
        let pos = layout(&d.nodes, plot_size());
        let px = |p: (f64, f64)| (p.0.round() as i32, p.1.round() as i32);
        for e in &d.edges {
            let color = kind_color(e.kind).mix(0.55);
            let (a, b) = (pos[e.from], pos[e.to]);
            area.draw(&PathElement::new(vec![px(a), px(b)], color.stroke_width(1)))?;
            if d.directed {
                draw_arrowhead(&area, a, b, d.nodes[e.to].kind.radius(), kind_color(e.kind))?;
            }
        }
        for (n, &p) in d.nodes.iter().zip(&pos) {
            draw_node(&area, n.kind, px(p))?;
        }
        let text = font(LABEL_SIZE - 4)
            .color(&RGBColor(30, 30, 30))
            .pos(Pos::new(HPos::Left, VPos::Top));
        for (i, b) in place_labels(&d.nodes, &pos) {
            area.draw_text(
                &d.nodes[i].label,
                &text,
                (b.0.round() as i32, b.1.round() as i32),
            )?;
        }
        draw_graph_legend(&side, d)
    }
}

fn draw_node<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    kind: NodeKind,
    p: (i32, i32),
) -> DrawResult<DB> {
    let r = kind.radius().round() as i32;
    match kind {
        NodeKind::Pose | NodeKind::Bias | NodeKind::Landmark => {
            let (fill, stroke) = if kind == NodeKind::Landmark {
                (RGBColor(240, 220, 236), LANDMARK_COLOR)
            } else {
                (RGBColor(225, 235, 250), POSE_COLOR)
            };
            area.draw(&Circle::new(p, r, fill.filled()))?;
            area.draw(&Circle::new(p, r, stroke.stroke_width(2)))
        }
        NodeKind::Factor(k) => area.draw(&Rectangle::new(
            [(p.0 - r, p.1 - r), (p.0 + r, p.1 + r)],
            kind_color(k).filled(),
        )),
        NodeKind::Measurement(k) => area.draw(&Circle::new(p, r, kind_color(k).filled())),
        NodeKind::Prior(_) => area.draw(&Circle::new(p, r, BLACK.filled())),
    }
}

/// An arrowhead at the rim of the target node.
fn draw_arrowhead<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    a: (f64, f64),
    b: (f64, f64),
    target_radius: f64,
    color: RGBColor,
) -> DrawResult<DB> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len = (dx * dx + dy * dy).sqrt();
    if len < target_radius + 2.0 {
        return Ok(());
    }
    let (ux, uy) = (dx / len, dy / len);
    let tip = (b.0 - ux * target_radius, b.1 - uy * target_radius);
    let (l, hw) = (7.0, 3.5);
    let base = (tip.0 - ux * l, tip.1 - uy * l);
    let pts = [
        tip,
        (base.0 - uy * hw, base.1 + ux * hw),
        (base.0 + uy * hw, base.1 - ux * hw),
    ];
    area.draw(&Polygon::new(
        pts.map(|p| (p.0.round() as i32, p.1.round() as i32))
            .to_vec(),
        color.filled(),
    ))
}

/// A legend row: the node drawn as swatch (or, without one, a line or arrow of the factor kind) and its text.
type LegendRow = (Option<NodeKind>, Option<FactorKind>, String);

/// The legend's rows: the variable kinds present, then one row per factor kind.
fn legend_rows(d: &GraphDrawing) -> Vec<LegendRow> {
    let mut rows: Vec<LegendRow> = vec![];
    let has = |k: NodeKind| d.nodes.iter().any(|n| n.kind == k);
    for (k, label) in [
        (NodeKind::Pose, "pose x"),
        (NodeKind::Landmark, "landmark l"),
        (NodeKind::Bias, "bias b"),
    ] {
        if has(k) {
            rows.push((Some(k), None, label.to_string()));
        }
    }
    let mut kinds: Vec<FactorKind> = vec![];
    for e in &d.edges {
        if !kinds.contains(&e.kind) {
            kinds.push(e.kind);
        }
    }
    for n in &d.nodes {
        if let NodeKind::Factor(k) | NodeKind::Measurement(k) | NodeKind::Prior(k) = n.kind
            && !kinds.contains(&k)
        {
            kinds.push(k);
        }
    }
    for k in kinds {
        let node = d.nodes.iter().find(|n| matches!(n.kind, NodeKind::Factor(x) | NodeKind::Measurement(x) | NodeKind::Prior(x) if x == k));
        let what = match (d.representation, node.map(|n| n.kind)) {
            (Representation::FactorGraph, _) => "factor",
            (Representation::BayesNet, Some(NodeKind::Prior(_))) => "prior",
            (Representation::BayesNet, Some(_)) => "z",
            (Representation::BayesNet, None) => "motion",
            (Representation::Mrf, _) => "edge",
        };
        rows.push((
            node.map(|n| n.kind),
            Some(k),
            format!("{what}: {}", k.name()),
        ));
    }
    rows
}

/// The legend: node kinds, then one row per factor kind present, then the counts.
fn draw_graph_legend<DB: DrawingBackend>(
    side: &DrawingArea<DB, Shift>,
    d: &GraphDrawing,
) -> DrawResult<DB> {
    const ROW: i32 = 28;
    let text = font(LEGEND_SIZE).pos(Pos::new(HPos::Left, VPos::Center));
    let rows = legend_rows(d);
    let bottom = 12 + 10 + ROW * rows.len() as i32;
    side.draw(&Rectangle::new(
        [(4, 12), (LEGEND_W as i32 - 12, bottom)],
        RGBColor(170, 170, 170).stroke_width(1),
    ))?;
    for (i, (node, kind, label)) in rows.iter().enumerate() {
        let y = 12 + 5 + ROW / 2 + ROW * i as i32;
        match (node, kind) {
            (Some(n), _) => draw_node(side, *n, (30, y))?,
            (None, Some(k)) if d.directed => {
                side.draw(&PathElement::new(
                    vec![(14, y), (40, y)],
                    kind_color(*k).stroke_width(2),
                ))?;
                draw_arrowhead(
                    side,
                    (14.0, y as f64),
                    (46.0, y as f64),
                    0.0,
                    kind_color(*k),
                )?;
            }
            (None, Some(k)) => side.draw(&PathElement::new(
                vec![(14, y), (46, y)],
                kind_color(*k).stroke_width(2),
            ))?,
            (None, None) => {}
        }
        side.draw_text(label, &text, (58, y))?;
    }
    let style = font(NOTE_SIZE).color(&GREY_TEXT);
    let lines = [
        format!("{} nodes, {} edges", d.nodes.len(), d.edges.len()),
        "layout: the map (the".to_string(),
        "file's estimate), nodes".to_string(),
        "nudged apart".to_string(),
        "labels that would".to_string(),
        "overlap are left out".to_string(),
    ];
    for (i, line) in lines.iter().enumerate() {
        side.draw_text(line, &style, (8, bottom + 14 + 24 * i as i32))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::test_util::*;
    use super::*;
    use crate::sim::{SimOptions, World, simulate};

    #[test]
    fn lab1_figures_in_every_representation() {
        let p = simulate(World::Lab1, &SimOptions::default()).unwrap();
        let dir = temp_dir("graph");
        for (r, word) in [
            (Representation::FactorGraph, "factor: range-bearing"),
            (Representation::BayesNet, "z: range-bearing"),
            (Representation::Mrf, "edge: range-bearing"),
        ] {
            let d = graph_drawing(&p, &p.initial, r, None).unwrap();
            let svg = dir.join("g.svg");
            graph_figure(&d, &svg).unwrap();
            assert_svg(&svg, &[r.title(), word, "x0", "l0", "pose x"]);
            let png = dir.join("g.png");
            graph_figure(&d, &png).unwrap();
            assert_png(&png, 20_000);
        }
        cleanup(&dir);
    }

    #[test]
    fn labels_never_overlap_and_nodes_are_pushed_apart() {
        let p = simulate(World::Lab1, &SimOptions::default()).unwrap();
        let d = graph_drawing(&p, &p.initial, Representation::FactorGraph, None).unwrap();
        let pos = layout(&d.nodes, plot_size());
        let labels = place_labels(&d.nodes, &pos);
        // Landmarks come first and all ten fit; many poses are labelled too.
        assert!(
            labels
                .iter()
                .filter(|(i, _)| d.nodes[*i].kind == NodeKind::Landmark)
                .count()
                == 10
        );
        assert!(labels.len() > 40, "{} labels", labels.len());
        for (a, (_, p)) in labels.iter().enumerate() {
            for (_, q) in &labels[a + 1..] {
                assert!(
                    !(p.0 < q.2 && q.0 < p.2 && p.1 < q.3 && q.1 < p.3),
                    "{p:?} {q:?}"
                );
            }
        }
        // Repulsion: the closest pair of variable nodes is farther apart than in the raw map layout.
        let vars: Vec<usize> = (0..d.nodes.len())
            .filter(|&i| d.nodes[i].kind.is_variable())
            .collect();
        let closest = |pos: &[(f64, f64)]| {
            let mut m = f64::INFINITY;
            for (a, &i) in vars.iter().enumerate() {
                for &j in &vars[a + 1..] {
                    m = m.min((pos[i].0 - pos[j].0).hypot(pos[i].1 - pos[j].1));
                }
            }
            m
        };
        let raw = anchors(&d.nodes, plot_size());
        // The loop ends where it began: on the raw map some poses nearly coincide.
        assert!(closest(&raw) < 4.0, "raw closest {:.2} px", closest(&raw));
        assert!(
            closest(&pos) > 8.0,
            "closest variables {:.2} px apart",
            closest(&pos)
        );
    }

    #[test]
    fn bad_window_is_an_error() {
        let p = simulate(World::Lab1, &SimOptions::default()).unwrap();
        for w in [5..5, 0..1000] {
            let e = graph_drawing(&p, &p.initial, Representation::Mrf, Some(w)).unwrap_err();
            assert!(matches!(e, PlotError::InvalidInput(_)), "{e}");
        }
    }
}
