//! `--covariances FILE.json|csv`: the marginals as a table.

use super::Marginals;
use crate::factors::Var;
use crate::graph::Problem;
use serde::Serialize;
use std::io::{self, Write};
use std::path::Path;

/// The file formats of [`write_marginals`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TableFormat {
    /// One JSON object: the data set's name, the order of the upper-triangle terms, and one entry per variable.
    Json,
    /// One row per variable: `kind,id,held` then the upper triangle `xx,xy,xtheta,yy,ytheta,thetatheta` (blank past the dimension).
    Csv,
}

impl TableFormat {
    /// By extension: `.json` or `.csv` (any case); `None` otherwise.
    pub fn from_path(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "json" => Some(Self::Json),
            "csv" => Some(Self::Csv),
            _ => None,
        }
    }
}

#[derive(Serialize)]
struct JsonEntry<'a> {
    kind: &'a str,
    id: i64,
    held: bool,
    covariance: Vec<f64>,
}

#[derive(Serialize)]
struct Terms {
    pose: [&'static str; 6],
    landmark: [&'static str; 3],
}

#[derive(Serialize)]
struct JsonTable<'a> {
    dataset: &'a str,
    /// The order of each kind's upper triangle.
    upper_triangle: Terms,
    variables: Vec<JsonEntry<'a>>,
}

const POSE_TERMS: [&str; 6] = ["xx", "xy", "xtheta", "yy", "ytheta", "thetatheta"];
const LANDMARK_TERMS: [&str; 3] = ["xx", "xy", "yy"];

/// Kind name and file id of a pose or landmark (biases are not written).
fn kind_and_id(problem: &Problem, var: Var) -> Option<(&'static str, i64)> {
    match var {
        Var::Pose(i) => Some(("pose", problem.pose_ids.get(i).copied().unwrap_or(i as i64))),
        Var::Landmark(j) => Some((
            "landmark",
            problem.landmark_ids.get(j).copied().unwrap_or(j as i64),
        )),
        Var::Bias(_) => None,
    }
}

/// Write each pose's and landmark's file id, kind, whether it is held, and the upper triangle of its
/// covariance to `w`: JSON (one object, `variables` in order) or CSV (`kind,id,held,xx,xy,xtheta,yy,ytheta,
/// thetatheta`; a landmark's row leaves the θ columns empty).
pub fn write_marginals(
    w: &mut impl Write,
    problem: &Problem,
    marginals: &Marginals,
    format: TableFormat,
) -> io::Result<()> {
    let rows = marginals
        .entries
        .iter()
        .filter_map(|m| kind_and_id(problem, m.var).map(|(k, id)| (k, id, m)));
    match format {
        TableFormat::Json => {
            let table = JsonTable {
                dataset: &problem.name,
                upper_triangle: Terms {
                    pose: POSE_TERMS,
                    landmark: LANDMARK_TERMS,
                },
                variables: rows
                    .map(|(kind, id, m)| JsonEntry {
                        kind,
                        id,
                        held: m.held,
                        covariance: m.upper_triangle(),
                    })
                    .collect(),
            };
            serde_json::to_writer(&mut *w, &table)?;
            writeln!(w)
        }
        TableFormat::Csv => {
            writeln!(w, "kind,id,held,{}", POSE_TERMS.join(","))?;
            for (kind, id, m) in rows {
                let c = &m.covariance;
                let cell = |i: usize, j: usize| {
                    if i < m.dim() && j < m.dim() {
                        format!("{:e}", c[i][j])
                    } else {
                        String::new()
                    }
                };
                let cells: Vec<String> = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
                    .iter()
                    .map(|&(i, j)| cell(i, j))
                    .collect();
                writeln!(w, "{kind},{id},{},{}", m.held, cells.join(","))?;
            }
            Ok(())
        }
    }
}
