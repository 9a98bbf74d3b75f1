//! `graphslam solve FILE`: read, solve (with association or the noise estimate when asked), write, draw
//! and report. The flags are in `args`, the table in `table`.

mod args;
mod table;

pub use args::*;
use table::*;

use super::progress;
use super::{CliResult, note, print_out};
use graphslam::assoc::reassociate::{ReassociateOptions, reassociate};
use graphslam::assoc::{self, AssocOptions, AssociationReport, Method};
use graphslam::io::trajectory::{Selection, TrajectoryFormat, write_trajectory_path};
use graphslam::io::{self, ReadOptions, ReadReport};
use graphslam::lab::NoiseOverride;
use graphslam::output;
use graphslam::plot;
use graphslam::report::SolveReport;
use graphslam::sighting::Sightings;
use graphslam::solve;
use graphslam::solve::chordal::{self, InitMethod};
use graphslam::solve::covariance::{Marginals, TableFormat, write_marginals};
use graphslam::solve::vce::{self, VceOptions};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// What `solve`, `view` and `diagnose` start from ([`prepare`]).
pub(super) struct Prepared {
    /// The problem as it will be solved (sightings to associate taken out, noise overridden, initialised).
    pub problem: graphslam::Problem,
    /// What the reader reported.
    pub read: ReadReport,
    /// The lab noise written with the solved graph.
    pub noise: Option<graphslam::lab::LabNoise>,
    /// The start taken (`--init`; `auto` resolved).
    pub start: InitMethod,
    /// Time spent computing that start (s): not part of the optimizer's time.
    pub seconds_init: f64,
    /// Time spent reading the file (s).
    pub seconds_read: f64,
    /// The sightings to associate, and how, when the association runs.
    pub association: Option<(Method, Sightings)>,
}

/// Read the file (with a progress line for a long read), print the reader's warnings, refuse an overwrite
/// of the input before any work is done, take the sightings out for data association, apply the noise
/// override and the start.
pub(super) fn prepare(args: &SolveArgs) -> Result<Prepared, Box<dyn std::error::Error>> {
    let read_opts = ReadOptions {
        skip_unknown: args.skip_unknown,
        range_bias: args.range_bias,
        odometry_sigmas: args.odometry_noise,
        range_sigma: args.range_sigma,
        bearing_sigma: args.bearing_sigma,
        range_scale: args.range_scale,
        estimate_range_scale: args.estimate_range_scale,
        noise_format: args.noise_format,
    };
    let ticker = progress::reading(progress::wanted(args.json), &args.file);
    let t_read = Instant::now();
    let read = io::read_path_with_report(&args.file, args.format, &read_opts);
    let seconds_read = t_read.elapsed().as_secs_f64();
    ticker.stop();
    let (mut problem, read_report) = read?;
    for w in read_report.warnings() {
        note(&format!("warning: {}: {w}", args.file.display()));
    }
    // Refuse an overwrite before any work is done.
    let protect = inputs(&args.file, &read_report);
    if let Some(out) = &args.output {
        output::check_target(out, &protect, args.force)?;
    }
    if let Some(dir) = &args.figures {
        output::check_target(&dir.join("figure.png"), &protect, args.force)?;
    }
    for out in [&args.covariances, &args.trajectory, &args.truth_trajectory]
        .into_iter()
        .flatten()
    {
        output::check_target(out, &protect, args.force)?;
    }
    if args.truth_trajectory.is_some() && !problem.truth.as_ref().is_some_and(|t| t.has_poses()) {
        return Err(format!(
            "{}: --truth-trajectory: the file has no ground truth of the poses",
            args.file.display()
        )
        .into());
    }
    let association = association(args, &mut problem, &read_report)?;
    let noise = NoiseOverride {
        motion: args.motion_noise,
        measurement: args.measurement_noise,
    }
    .apply(&mut problem, read_report.lab_noise)?;
    let t_init = Instant::now();
    let start = match args.init {
        InitMethod::Auto => {
            let (method, values) = chordal::auto_estimate(&problem, !args.robust.is_empty())
                .map_err(|e| at_file(&args.file, e))?;
            problem.initial = values;
            method
        }
        InitMethod::File => InitMethod::File,
        // Under a robust setting the relaxation graduates the outlier-prone factors out as it goes, so
        // false loop closures do not bend the start.
        InitMethod::Chordal if !args.robust.is_empty() => {
            let robust = args::robust_config(&args.robust);
            problem.initial = chordal::chordal_robust(&problem, &problem.initial, &robust)
                .map_err(|e| at_file(&args.file, e))?;
            InitMethod::Chordal
        }
        method => {
            problem.initial =
                chordal::initial_estimate(&problem, method).map_err(|e| at_file(&args.file, e))?;
            method
        }
    };
    Ok(Prepared {
        problem,
        read: read_report,
        noise,
        start,
        seconds_init: t_init.elapsed().as_secs_f64(),
        seconds_read,
        association,
    })
}

pub fn run(args: SolveArgs) -> CliResult {
    let t0 = Instant::now();
    let Prepared {
        problem,
        noise,
        start,
        seconds_init,
        seconds_read,
        association,
        ..
    } = prepare(&args)?;
    let record = args.figures.is_some() && problem.truth.is_some();
    let mut opts = options(&args, record);
    let (callback, ticker) = progress::solving(progress::wanted(args.json), opts.max_iterations);
    opts.progress = callback;
    // A solver error names its variable or factor (with its line where the problem was read); the file
    // comes first, as in a reader's errors.
    let solve_options = opts;
    // The diagnosis looks at the problem as read (before any noise estimate).
    let loaded = if args.diagnose {
        problem.clone()
    } else {
        graphslam::Problem::default()
    };
    let Solved {
        problem,
        solution,
        noise,
        estimate,
        reassigned,
        assoc_report,
        assoc_drawn,
    } = solve_step(&args, problem, noise, association, &solve_options)?;
    ticker.stop();
    write_trajectories(&args, &problem, &solution)?;
    let t_write = Instant::now();
    if let Some(out) = &args.output {
        io::write_path_with_noise(out, &problem, &solution.values, noise.as_ref())
            .map_err(|e| format!("cannot write {}: {e}", out.display()))?;
    }
    let seconds_write = t_write.elapsed().as_secs_f64();
    let marginals = covariances(&args, &problem, &solution)?;
    let figures = match &args.figures {
        Some(dir) => draw(&problem, &solution, dir, marginals.as_ref(), &assoc_drawn)?,
        None => Vec::new(),
    };
    let mut report = SolveReport::new(&problem, &solution, t0.elapsed().as_secs_f64());
    report.figures = figures;
    // `--robust auto` on a landmark graph kept the answer from the joint relaxation it also started from.
    let relaxed = solution
        .compared_starts
        .is_some_and(|c| c.kept == "relaxation");
    report.init = if relaxed {
        InitMethod::Chordal.name()
    } else {
        start.name()
    };
    report.seconds_init = seconds_init;
    report.seconds_read = seconds_read;
    report.seconds_write = seconds_write;
    report.noise_estimate = estimate;
    if let Some(o) = &mut report.outliers {
        o.reassociated = reassigned;
    }
    if args.diagnose {
        report.diagnosis = Some(graphslam::diagnose::diagnose(&loaded, &solve_options));
    }
    print_report(&args, &report, assoc_report.as_ref())?;
    Ok(ExitCode::SUCCESS)
}

/// `solve --figures DIR`: the run's figures, and the association's when one was made.
fn draw(
    problem: &graphslam::Problem,
    solution: &solve::Solution,
    dir: &Path,
    marginals: Option<&Marginals>,
    assoc_drawn: &Option<(Sightings, Vec<usize>)>,
) -> Result<Vec<PathBuf>, Box<dyn std::error::Error>> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let name = if problem.name.is_empty() {
        "graph"
    } else {
        problem.name.as_str()
    };
    let mut figures = plot::run_figures(problem, solution, name, dir, false, marginals)?;
    if let Some((sightings, assignment)) = assoc_drawn {
        figures.push(association_figure(
            problem, solution, sightings, assignment, name, dir,
        )?);
    }
    for f in &figures {
        note(&format!("wrote {}", f.display()));
    }
    Ok(figures)
}

/// The report as JSON (`--json`) or as the table, with the association's line.
fn print_report(
    args: &SolveArgs,
    report: &SolveReport,
    assoc_report: Option<&AssociationReport>,
) -> Result<(), Box<dyn std::error::Error>> {
    if args.json {
        let json = WithAssociation {
            report,
            association: assoc_report,
        };
        print_out(&format!("{}\n", serde_json::to_string(&json)?))?;
    } else {
        let mut text = table(report);
        if let Some(a) = assoc_report {
            text.push_str(&association_line(a));
        }
        print_out(&text)?;
    }
    Ok(())
}

/// The solve step of `solve` and `view`: data association when asked for (with `--measurement-noise` on
/// the anonymous sightings too), else the noise estimate when asked for, else the solve with its second
/// chance for rejected sightings.
pub(super) fn solve_step(
    args: &SolveArgs,
    problem: graphslam::Problem,
    noise: Option<graphslam::lab::LabNoise>,
    association: Option<(Method, Sightings)>,
    options: &solve::Options,
) -> Result<Solved, Box<dyn std::error::Error>> {
    let association = match (association, args.measurement_noise) {
        (Some((m, mut s)), Some(q)) => {
            // The new Q goes on the anonymous range-bearing sightings too.
            let q = graphslam::factors::Information::from_sigmas(&q)?;
            for x in &mut s.list {
                if x.factor.kind() == graphslam::factors::FactorKind::RangeBearing {
                    *x.factor.information_mut() = q;
                }
            }
            Some((m, s))
        }
        (a, _) => a,
    };
    match association {
        Some((method, sightings)) => {
            solve_associated(args, problem, noise, method, sightings, options)
        }
        None => match args.estimate_noise {
            None => solve_with_second_chance(args, problem, noise, options),
            Some(g) => solve_estimating_noise(args, problem, noise, g, options),
        },
    }
}

/// What the solve step leaves for output: the problem as finally solved (associated, rescaled or with moved
/// sightings), its solution, and what each step reports.
pub(super) struct Solved {
    pub problem: graphslam::Problem,
    pub solution: solve::Solution,
    pub noise: Option<graphslam::lab::LabNoise>,
    pub estimate: Option<vce::NoiseReport>,
    pub reassigned: Vec<graphslam::assoc::reassociate::Reassignment>,
    pub assoc_report: Option<AssociationReport>,
    pub assoc_drawn: Option<(Sightings, Vec<usize>)>,
}

impl Solved {
    fn plain(
        problem: graphslam::Problem,
        solution: solve::Solution,
        noise: Option<graphslam::lab::LabNoise>,
    ) -> Self {
        Self {
            problem,
            solution,
            noise,
            estimate: None,
            reassigned: Vec::new(),
            assoc_report: None,
            assoc_drawn: None,
        }
    }
}

/// Data association over the sightings taken out of the problem, then the solve of what it built.
fn solve_associated(
    args: &SolveArgs,
    problem: graphslam::Problem,
    noise: Option<graphslam::lab::LabNoise>,
    method: Method,
    sightings: Sightings,
    options: &solve::Options,
) -> Result<Solved, Box<dyn std::error::Error>> {
    let defaults = AssocOptions::default();
    let opts = AssocOptions {
        method,
        gate: args.gate.unwrap_or(defaults.gate),
        merge_threshold: args.merge_threshold.unwrap_or(defaults.merge_threshold),
        solve_every: args.solve_every.unwrap_or(defaults.solve_every),
        ..defaults
    };
    let a = assoc::associate(&problem, &sightings, &opts, options)
        .map_err(|e| at_file(&args.file, e))?;
    Ok(Solved {
        assoc_report: Some(a.report),
        assoc_drawn: Some((sightings, a.assignment)),
        ..Solved::plain(a.problem, a.solution, noise)
    })
}

/// The solve, then (after a robust one, unless `--no-reassociate`) the second chance for rejected sightings.
fn solve_with_second_chance(
    args: &SolveArgs,
    problem: graphslam::Problem,
    noise: Option<graphslam::lab::LabNoise>,
    options: &solve::Options,
) -> Result<Solved, Box<dyn std::error::Error>> {
    let s = solve::solve(&problem, options).map_err(|e| at_file(&args.file, e))?;
    let again = if args.no_reassociate {
        None
    } else {
        reassociate(&problem, &s, options, &ReassociateOptions::default())
            .map_err(|e| at_file(&args.file, e))?
    };
    Ok(match again {
        Some(r) => Solved {
            reassigned: r.moves,
            ..Solved::plain(r.problem, r.solution, noise)
        },
        None => Solved::plain(problem, s, noise),
    })
}

/// `--estimate-noise`: the noise scales estimated with the solve; the problem and the lab noise rescaled.
fn solve_estimating_noise(
    args: &SolveArgs,
    problem: graphslam::Problem,
    noise: Option<graphslam::lab::LabNoise>,
    grouping: GroupingArg,
    options: &solve::Options,
) -> Result<Solved, Box<dyn std::error::Error>> {
    let vce_options = VceOptions {
        grouping: grouping.into(),
        ..VceOptions::default()
    };
    let est =
        vce::estimate_noise(&problem, options, &vce_options).map_err(|e| at_file(&args.file, e))?;
    let noise = noise.map(|n| graphslam::lab::estimated_lab_noise(n, &est));
    Ok(Solved {
        estimate: Some(est.report(vce_options.grouping)),
        ..Solved::plain(est.problem, est.solution, noise)
    })
}

/// `NAME-association.png`: each sighting as a ray from its pose to where it places its landmark, coloured by
/// the landmark it was given.
fn association_figure(
    problem: &graphslam::Problem,
    solution: &solve::Solution,
    sightings: &Sightings,
    assignment: &[usize],
    name: &str,
    dir: &Path,
) -> Result<PathBuf, plot::PlotError> {
    let v = &solution.values;
    let placed: Vec<_> = sightings
        .list
        .iter()
        .zip(assignment)
        .filter(|(_, j)| **j < v.landmarks.len())
        .filter_map(|(s, &j)| match s.factor.landmark_hint(v) {
            Some((_, graphslam::factors::LandmarkHint::At(p))) => {
                let x = v.poses.get(s.pose())?;
                Some((graphslam::Point2::new(x.x, x.y), p, j))
            }
            _ => None,
        })
        .collect();
    let truth: Vec<_> = problem
        .truth
        .as_ref()
        .map(|t| t.landmarks.iter().flatten().copied().collect())
        .unwrap_or_default();
    let title = format!("{name}: sightings by assigned landmark");
    let layers = plot::AssociationLayers {
        title: &title,
        poses: &v.poses,
        landmarks: &v.landmarks,
        truth_landmarks: (!truth.is_empty()).then_some(&truth[..]),
        sightings: &placed,
    };
    let path = dir.join(format!("{name}-association.png"));
    plot::association_figure(&layers, &path)?;
    Ok(path)
}

/// `--trajectory` and `--truth-trajectory`.
fn write_trajectories(
    args: &SolveArgs,
    problem: &graphslam::Problem,
    solution: &solve::Solution,
) -> Result<(), String> {
    let write = |out: &Path, poses: &[Option<graphslam::Pose2>], selection| {
        write_trajectory_path(out, problem, poses, selection)
            .map_err(|e| format!("cannot write {}: {e}", out.display()))?;
        note(&format!("wrote {}", out.display()));
        Ok::<(), String>(())
    };
    if let Some(out) = &args.trajectory {
        let kitti = TrajectoryFormat::from_path(out) == Some(TrajectoryFormat::Kitti);
        let selection = if kitti && args.truth_trajectory.is_some() {
            Selection::WithTruth
        } else {
            Selection::All
        };
        let poses: Vec<_> = solution.values.poses.iter().copied().map(Some).collect();
        write(out, &poses, selection)?;
    }
    if let (Some(out), Some(truth)) = (&args.truth_trajectory, &problem.truth) {
        write(out, &truth.poses, Selection::All)?;
    }
    Ok(())
}

/// The marginals at the solution, for `--covariances` (written here; an error fails the run) and the
/// figures' ellipses (left out, with a warning, when they cannot be computed). Each factor counts with its
/// final robust weight (1 after --refine).
fn covariances(
    args: &SolveArgs,
    problem: &graphslam::Problem,
    solution: &solve::Solution,
) -> Result<Option<Marginals>, String> {
    if args.covariances.is_none() && args.figures.is_none() {
        return Ok(None);
    }
    // After --refine the last pass weighed every factor 1.
    let weights = solution.weights.as_deref().filter(|_| !args.refine);
    let m = Marginals::all(problem, &solution.values, weights);
    let Some(out) = &args.covariances else {
        if let Err(e) = &m {
            note(&format!("warning: no uncertainty ellipses: {e}"));
        }
        return Ok(m.ok());
    };
    let m = m.map_err(|e| format!("{}: covariances: {e}", args.file.display()))?;
    let format = TableFormat::from_path(out).expect("checked by the parser");
    output::write_file(out, |w| write_marginals(w, problem, &m, format))
        .map_err(|e| format!("cannot write {}: {e}", out.display()))?;
    note(&format!(
        "wrote {} ({} covariances in {:.3} s)",
        out.display(),
        m.entries.len(),
        m.seconds
    ));
    Ok(Some(m))
}
