//! The map layout in pixels: each node at its map anchor, nudged apart by rounds of repulsion, and the
//! labels placed greedily where they cover nothing. Shared by the DOT output (its `pos`) and the figure, so
//! the two show the same picture.

use super::*;

/// Pixel positions of every node in a `w × h` area: [`anchors`], then repulsion.
pub(super) fn layout(nodes: &[GraphNode], size: (f64, f64)) -> Vec<(f64, f64)> {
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
pub(super) type LabelBox = (f64, f64, f64, f64);

/// Greedy label placement: landmarks first, then the other variables in order; each label tries right, above,
/// left and below its node and is kept at the first place inside the area that covers no kept label and no
/// other variable.
pub(super) fn place_labels(nodes: &[GraphNode], pos: &[(f64, f64)]) -> Vec<(usize, LabelBox)> {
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

/// The drawing area's size: the figure less the title strip and the legend strip.
pub(super) fn plot_size() -> (f64, f64) {
    (
        (FIGURE_SIZE.0 - LEGEND_W) as f64,
        (FIGURE_SIZE.1 - TITLE_STRIP) as f64,
    )
}

pub(super) const LEGEND_W: u32 = 250;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{SimOptions, World, simulate};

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
}
