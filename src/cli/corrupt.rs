//! `graphslam corrupt`: planted outliers, written as a graph file and a sidecar that names the false factors.

use super::{CliResult, UsageError, note, parse_number};
use clap::Args;
use graphslam::corrupt::{self, CorruptOptions, OutlierKind};
use graphslam::io::{self, Format, ReadOptions};
use graphslam::output::{self, Inputs};
use serde::Serialize;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

fn parse_fraction(s: &str) -> Result<f64, String> {
    let v = parse_number(s)?;
    if v > 0.0 && v <= 10.0 {
        Ok(v)
    } else {
        Err(format!(
            "the outlier fraction must be in (0, 10], got {v:?}"
        ))
    }
}

fn parse_kind(s: &str) -> Result<OutlierKind, String> {
    OutlierKind::parse(s.trim())
        .ok_or_else(|| format!("unknown outlier kind '{s}' (expected loops or sightings)"))
}

#[derive(Debug, Args)]
pub struct CorruptArgs {
    /// The graph file to corrupt (any format `solve` reads).
    pub file: PathBuf,
    /// Outliers as a fraction of the true loop closures (or sightings), in (0, 10].
    #[arg(long, value_parser = parse_fraction)]
    pub outliers: f64,
    /// loops: false loop closures between random poses; sightings: wrong landmark ids on sightings.
    #[arg(long, default_value = "loops", value_parser = parse_kind)]
    pub kind: OutlierKind,
    /// Seed of the random choices (same seed, same corruption).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The corrupted graph (g2o, or TORO for `.graph`); the false factors go to OUT.outliers.json.
    #[arg(long)]
    pub out: PathBuf,
    /// Input format (as for `solve`).
    #[arg(long, default_value = "auto", value_parser = super::solve::parse_format)]
    pub format: Format,
    /// Overwrite the input file if OUT names it (the write is still atomic).
    #[arg(long)]
    pub force: bool,
}

/// One planted outlier, as the sidecar records it.
#[derive(Debug, Serialize)]
struct FalseFactor {
    /// Index among the output file's factors (edge lines, in order).
    factor: usize,
    kind: &'static str,
    /// The file ids of the variables it links (poses, then the landmark).
    ids: Vec<i64>,
    /// A sighting given a wrong landmark: the ids it had, its true landmark last.
    #[serde(skip_serializing_if = "Option::is_none")]
    true_ids: Option<Vec<i64>>,
}

#[derive(Debug, Serialize)]
struct Sidecar {
    source: String,
    graph: String,
    kind: &'static str,
    fraction: f64,
    seed: u64,
    factors: usize,
    false_factors: Vec<FalseFactor>,
}

/// `OUT.outliers.json` beside `OUT`.
pub fn sidecar_path(out: &Path) -> PathBuf {
    let mut name = out.file_name().unwrap_or_default().to_os_string();
    name.push(".outliers.json");
    out.with_file_name(name)
}

pub fn run(args: CorruptArgs) -> CliResult {
    let problem = io::read_path(&args.file, args.format, &ReadOptions::default())?;
    let sidecar = sidecar_path(&args.out);
    if sidecar == args.out {
        return Err(Box::new(UsageError("--out needs a file name".into())));
    }
    let protect = Inputs {
        files: vec![args.file.clone()],
        folders: Vec::new(),
    };
    output::check_target(&args.out, &protect, args.force)?;
    output::check_target(&sidecar, &protect, args.force)?;
    let opts = CorruptOptions {
        fraction: args.outliers,
        kind: args.kind,
        seed: args.seed,
    };
    let c = corrupt::corrupt(&problem, &opts)?;
    let ids = |f: &graphslam::factors::Factor| -> Vec<i64> {
        f.vars()
            .iter()
            .map(|v| match *v {
                graphslam::factors::Var::Pose(i) => c.problem.pose_ids[i],
                graphslam::factors::Var::Landmark(j) => c.problem.landmark_ids[j],
                graphslam::factors::Var::Bias(b) => b as i64,
            })
            .collect()
    };
    let record = Sidecar {
        source: args.file.display().to_string(),
        graph: args.out.display().to_string(),
        kind: args.kind.name(),
        fraction: args.outliers,
        seed: args.seed,
        factors: c.problem.factors.len(),
        false_factors: c
            .false_factors
            .iter()
            .map(|&i| FalseFactor {
                factor: i,
                kind: c.problem.factors[i].kind().name(),
                ids: ids(&c.problem.factors[i]),
                // Wrong ids are written in place, so the input's factor `i` is the true sighting.
                true_ids: (args.kind == OutlierKind::Sightings).then(|| ids(&problem.factors[i])),
            })
            .collect(),
    };
    io::write_path(&args.out, &c.problem, &c.problem.initial)
        .map_err(|e| format!("cannot write {}: {e}", args.out.display()))?;
    let json = serde_json::to_string_pretty(&record)?;
    output::write_file(&sidecar, |w| w.write_all(json.as_bytes()))
        .map_err(|e| format!("cannot write {}: {e}", sidecar.display()))?;
    note(&format!(
        "wrote {} ({} factors, {} false) and {}",
        args.out.display(),
        c.problem.factors.len(),
        c.false_factors.len(),
        sidecar.display()
    ));
    Ok(ExitCode::SUCCESS)
}
