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
//!
//! In files, in the order a picture is made: this one holds the drawing's types and [`graph_drawing`];
//! `build` turns the problem (or its window) into nodes and edges for each representation; `layout` places
//! the nodes and their labels; `draw` writes the DOT file and draws the figure.

mod build;
mod draw;
mod layout;

pub use draw::{graph_figure, write_dot};

use super::*;
use crate::factors::FactorKind;
use crate::graph::{Problem, Values};
use build::{Builder, select};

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
    fn bad_window_is_an_error() {
        let p = simulate(World::Lab1, &SimOptions::default()).unwrap();
        for w in [5..5, 0..1000] {
            let e = graph_drawing(&p, &p.initial, Representation::Mrf, Some(w)).unwrap_err();
            assert!(matches!(e, PlotError::InvalidInput(_)), "{e}");
        }
    }
}
