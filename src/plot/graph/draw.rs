//! The drawing's two outputs: Graphviz DOT text with the layout's positions, and the PNG or SVG figure
//! (edges, arrowheads, nodes, labels and the legend), with the colours of the factor kinds both use.

use super::layout::{LEGEND_W, layout, place_labels, plot_size};
use super::*;
use crate::factors::FactorKind;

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

/// Write the drawing as Graphviz DOT: `graph` (lines) or `digraph` (arrows), one line per node and per edge,
/// node positions in points from the graph drawing's own layout (`layout.rs`).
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
