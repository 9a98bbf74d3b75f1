//! From the problem to the drawing's nodes and edges: the variables and factors of a pose window, and for
//! each representation its nodes (variables, factors, measurements, priors) with their map anchors and the
//! edges between them. Everything the layout and the outputs read is decided here.

use super::*;
use crate::factors::{FactorKind, Var};
use crate::graph::{Problem, Values};
use std::collections::BTreeMap;

/// The variables (poses, biases, landmarks) and factors of a window: its poses, the other variables a factor
/// links to one of them, and the factors all of whose variables are among these.
pub(super) fn select(
    problem: &Problem,
    window: Option<std::ops::Range<usize>>,
) -> (Vec<Var>, Vec<usize>) {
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

pub(super) struct Builder {
    pub(super) nodes: Vec<GraphNode>,
    pub(super) edges: Vec<GraphEdge>,
    /// Node of each variable.
    node_of: BTreeMap<Var, usize>,
}

impl Builder {
    pub(super) fn new(problem: &Problem, values: &Values, vars: &[Var]) -> Builder {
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

    pub(super) fn factor_graph(&mut self, problem: &Problem, factors: &[usize]) {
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

    pub(super) fn mrf(&mut self, problem: &Problem, factors: &[usize]) {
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

    pub(super) fn bayes_net(&mut self, problem: &Problem, factors: &[usize]) {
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
