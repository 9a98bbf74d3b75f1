//! `graphslam omega FILE` (Ω as it fills) and `graphslam graph FILE` (the problem as a picture).

use super::{CliResult, UsageError, note, print_out};
use clap::{Args, ValueEnum};
use graphslam::io::{self, Format, ReadOptions};
use graphslam::output::{self, Inputs};
use graphslam::plot;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PictureFormat {
    Png,
    Svg,
}

#[derive(Debug, Args)]
pub struct OmegaArgs {
    /// The graph file (any format `solve` reads).
    pub file: PathBuf,
    /// The folder for the pictures NAME-omega-{a-before-loop,b-after-loop,c-end,d-reduced}.EXT (created if
    /// missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Picture format.
    #[arg(long, value_enum, default_value = "png")]
    pub format: PictureFormat,
    /// A landmark sighted again after more than this many poses without a sighting closes a loop.
    #[arg(long, default_value_t = plot::DEFAULT_LOOP_GAP)]
    pub gap: usize,
    /// Input format (as `solve --format`).
    #[arg(long, default_value = "auto", value_parser = super::solve::parse_format)]
    pub input_format: Format,
    /// Overwrite files of the input data set if the folder holds them (still written atomically).
    #[arg(long)]
    pub force: bool,
}

/// The problem's name for file names and titles.
fn problem_name(problem: &graphslam::Problem) -> &str {
    if problem.name.is_empty() {
        "graph"
    } else {
        problem.name.as_str()
    }
}

fn protect(file: &Path) -> Inputs {
    Inputs {
        files: vec![file.to_path_buf()],
        folders: if file.is_dir() {
            vec![file.to_path_buf()]
        } else {
            vec![]
        },
    }
}

pub fn omega(args: OmegaArgs) -> CliResult {
    let problem = io::read_path(&args.file, args.input_format, &ReadOptions::default())?;
    let name = problem_name(&problem).to_string();
    let ext = match args.format {
        PictureFormat::Png => "png",
        PictureFormat::Svg => "svg",
    };
    let at_file = |e: &dyn std::fmt::Display| format!("{}: {e}", args.file.display());
    let seq =
        plot::omega_sequence(&problem, &problem.initial, args.gap).map_err(|e| at_file(&e))?;
    let targets: Vec<PathBuf> = seq
        .pictures
        .iter()
        .map(|p| args.out.join(format!("{name}-omega-{}.{ext}", p.name)))
        .collect();
    for t in &targets {
        output::check_target(t, &protect(&args.file), args.force)?;
    }
    std::fs::create_dir_all(&args.out)
        .map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let mut text = format!(
        "{name}: Ω linearized at the file's estimate; variables in time order (landmarks after the pose that \
         first sees them)\n"
    );
    text += &match seq.loop_closure {
        Some(k) => format!(
            "first loop closure: factor {} of {} in time order: {}\n",
            k + 1,
            seq.order.factors.len(),
            problem.describe_factor(seq.order.factors[k])
        ),
        None => format!(
            "no loop closure (no factor links non-consecutive poses, no landmark is seen again after more \
             than {} poses): pictures (c) and (d) only\n",
            args.gap
        ),
    };
    for (p, t) in seq.pictures.iter().zip(&targets) {
        let title = format!("{name}: Ω {}", short_caption(p.name));
        plot::omega_fill_figure(&title, p, t)?;
        note(&format!("wrote {}", t.display()));
        text += &format!("{}\n", p.summary());
    }
    print_out(&text)?;
    Ok(ExitCode::SUCCESS)
}

/// The title's part for each picture (the long caption goes to the summary).
fn short_caption(name: &str) -> &'static str {
    match name {
        "a-before-loop" => "(a) just before the first loop closure",
        "b-after-loop" => "(b) just after the first loop closure",
        "c-end" => "(c) at the end",
        _ => "(d) reduced: landmarks eliminated",
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AsArg {
    FactorGraph,
    BayesNet,
    Mrf,
}

#[derive(Debug, Args)]
pub struct GraphArgs {
    /// The graph file (any format `solve` reads).
    pub file: PathBuf,
    /// The representation: factor-graph (variables and factor squares), bayes-net (motion arrows,
    /// measurement nodes z, priors as roots) or mrf (variables, an edge per pair sharing a factor).
    #[arg(long = "as", value_enum, default_value = "factor-graph")]
    pub representation: AsArg,
    /// Output file: .dot (Graphviz), .svg or .png (drawn here, no Graphviz needed).
    #[arg(long)]
    pub out: PathBuf,
    /// Only poses A..B (A to B−1; A..=B includes B; indices as in the labels x0, x1, …), the landmarks they
    /// are linked to and the factors among these.
    #[arg(long, value_parser = parse_window)]
    pub poses: Option<(usize, usize)>,
    /// Input format (as `solve --format`).
    #[arg(long, default_value = "auto", value_parser = super::solve::parse_format)]
    pub input_format: Format,
    /// Overwrite the input file if OUT names it (the write is still atomic).
    #[arg(long)]
    pub force: bool,
}

/// `A..B` (half-open) or `A..=B` (inclusive), as a half-open `(start, end)`.
fn parse_window(s: &str) -> Result<(usize, usize), String> {
    let bad = || format!("'{s}' is not a pose window A..B or A..=B (A, B pose indices, A < B)");
    let (a, b, inclusive) = if let Some((a, b)) = s.split_once("..=") {
        (a, b, true)
    } else if let Some((a, b)) = s.split_once("..") {
        (a, b, false)
    } else {
        return Err(bad());
    };
    let a: usize = a.trim().parse().map_err(|_| bad())?;
    let b: usize = b.trim().parse().map_err(|_| bad())?;
    let end = if inclusive {
        b.checked_add(1).ok_or_else(bad)?
    } else {
        b
    };
    if a >= end {
        return Err(format!(
            "the pose window '{s}' is empty (A must be below B)"
        ));
    }
    Ok((a, end))
}

pub fn graph(args: GraphArgs) -> CliResult {
    let ext = args
        .out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if !matches!(ext.as_deref(), Some("dot" | "gv" | "svg" | "png")) {
        return Err(Box::new(UsageError(format!(
            "--out {}: the file name must end in .dot, .svg or .png",
            args.out.display()
        ))));
    }
    let problem = io::read_path(&args.file, args.input_format, &ReadOptions::default())?;
    let np = problem.num_poses();
    if let Some((a, b)) = args.poses
        && b > np
    {
        return Err(Box::new(UsageError(format!(
            "--poses {a}..{b}: {} has {np} poses (indices 0..{np})",
            args.file.display()
        ))));
    }
    output::check_target(&args.out, &protect(&args.file), args.force)?;
    let representation = match args.representation {
        AsArg::FactorGraph => plot::Representation::FactorGraph,
        AsArg::BayesNet => plot::Representation::BayesNet,
        AsArg::Mrf => plot::Representation::Mrf,
    };
    let window = args.poses.map(|(a, b)| a..b);
    let drawing = plot::graph_drawing(&problem, &problem.initial, representation, window)?;
    if matches!(ext.as_deref(), Some("dot" | "gv")) {
        plot::write_dot(&drawing, &args.out)
            .map_err(|e| format!("cannot write {}: {e}", args.out.display()))?;
    } else {
        plot::graph_figure(&drawing, &args.out)?;
    }
    print_out(&format!(
        "{}: {} nodes, {} edges; wrote {}\n",
        drawing.title,
        drawing.nodes.len(),
        drawing.edges.len(),
        args.out.display()
    ))?;
    Ok(ExitCode::SUCCESS)
}
