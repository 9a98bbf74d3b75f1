//! The bodies of the fuzz targets, shared by the libFuzzer binaries (`fuzz_targets/`) and the `replay` tool.
//!
//! A target takes raw bytes and must return for every input: a reader or solver error is a normal outcome, a
//! panic (or abort, or a hang past libFuzzer's `-timeout`) is a crash.
//!
//! - The graph formats (g2o, TORO, GTSAM) are parsed from memory with their `parse_str`.
//! - The data sets are several files: the input is split at NUL bytes into the set's files in a fixed order
//!   (Plaza: DR, TD, GT, TL; UTIAS: Odometry, Measurement, Barcodes, Groundtruth, Landmark_Groundtruth;
//!   Freiburg: sensor_data, world). Files past the last part are absent, so the optional-file paths are
//!   reached too. The first byte of a data-set input selects reader options (see [`dataset_options`]).
//! - `solve` parses a small g2o problem (every factor type, via the lab's extension tags) and runs every
//!   algorithm on it under a small iteration cap; the first byte selects the robust kernel and LM damping.

use std::cell::RefCell;
use std::path::{Path, PathBuf};

use graphslam::factors::noise::RobustKernel;
use graphslam::io::{self, Format, RangeBias, ReadOptions};
use graphslam::solve::{
    self, Algorithm, LinearSolver, LmDamping, LmOptions, Options, RobustConfig, robust::Selector,
};

/// Separates the files of a multi-file set in one input.
pub const SEPARATOR: u8 = 0;

/// The targets, by name (the names of the binaries in `fuzz_targets/`).
pub const TARGETS: &[&str] = &[
    "g2o", "toro", "gtsam", "plaza", "utias", "freiburg", "solve",
];

/// Run target `name` on `data`. Panics (by design) when the library panics.
pub fn run(name: &str, data: &[u8]) {
    match name {
        "g2o" => g2o(data),
        "toro" => toro(data),
        "gtsam" => gtsam(data),
        "plaza" => plaza(data),
        "utias" => utias(data),
        "freiburg" => freiburg(data),
        "solve" => solve_g2o(data),
        _ => panic!("unknown fuzz target '{name}' (expected one of {TARGETS:?})"),
    }
}

fn text(data: &[u8]) -> std::borrow::Cow<'_, str> {
    String::from_utf8_lossy(data)
}

pub fn g2o(data: &[u8]) {
    let _ = io::g2o::parse_str(&text(data), Path::new("fuzz.g2o"), &ReadOptions::default());
}

pub fn toro(data: &[u8]) {
    let _ = io::toro::parse_str(
        &text(data),
        Path::new("fuzz.graph"),
        &ReadOptions::default(),
    );
}

pub fn gtsam(data: &[u8]) {
    let _ = io::gtsam::parse_str(&text(data), Path::new("fuzz.txt"), &ReadOptions::default());
}

/// Reader options from one byte: bit 0 `skip_unknown`, bits 1–2 the range bias (none, shared, per beacon),
/// bit 3 `estimate_range_scale`, bit 4 a known range scale of 0.5, bit 5 odd sigmas (tiny odometry, huge
/// range), so the option paths of every data-set reader are exercised.
pub fn dataset_options(b: u8) -> ReadOptions {
    let mut o = ReadOptions {
        skip_unknown: b & 1 != 0,
        range_bias: match (b >> 1) & 3 {
            1 => RangeBias::Shared,
            2 => RangeBias::PerBeacon,
            _ => RangeBias::None,
        },
        estimate_range_scale: b & 8 != 0,
        ..ReadOptions::default()
    };
    if b & 16 != 0 {
        o.range_scale = Some(0.5);
    }
    if b & 32 != 0 {
        o.odometry_sigmas = Some([1e-9, 1e-9, 1e-9]);
        o.range_sigma = Some(1e9);
        o.bearing_sigma = Some(1e-9);
    }
    o
}

thread_local! {
    /// This process's scratch folder for multi-file sets (in memory where /dev/shm exists).
    static SCRATCH: RefCell<Option<PathBuf>> = const { RefCell::new(None) };
}

fn scratch_dir() -> PathBuf {
    SCRATCH.with(|s| {
        s.borrow_mut()
            .get_or_insert_with(|| {
                // run.sh names one folder for the whole run (fork mode starts many processes) and removes it.
                if let Some(d) = std::env::var_os("GRAPHSLAM_FUZZ_SCRATCH") {
                    let d = PathBuf::from(d);
                    std::fs::create_dir_all(&d).expect("scratch folder");
                    return d;
                }
                let base = Path::new("/dev/shm");
                let base = if base.is_dir() {
                    base.to_path_buf()
                } else {
                    std::env::temp_dir()
                };
                let dir = base.join(format!("graphslam-fuzz-{}", std::process::id()));
                std::fs::create_dir_all(&dir).expect("scratch folder");
                dir
            })
            .clone()
    })
}

/// Write the NUL-separated parts of `data` as `names` (in order) into the scratch folder, removing the files
/// of names past the last part, and return the folder.
pub fn write_set(data: &[u8], names: &[&str]) -> PathBuf {
    let dir = scratch_dir();
    let mut parts = data.split(|&b| b == SEPARATOR);
    for name in names {
        let path = dir.join(name);
        match parts.next() {
            Some(bytes) => std::fs::write(&path, bytes).expect("write scratch file"),
            None => {
                let _ = std::fs::remove_file(&path);
            }
        }
    }
    dir
}

fn read_set(data: &[u8], names: &[&str], format: Format) {
    let Some((&opt, rest)) = data.split_first() else {
        return;
    };
    let dir = write_set(rest, names);
    let _ = io::read_path_with_report(&dir, format, &dataset_options(opt));
}

pub const PLAZA_FILES: &[&str] = &["Fuzz_DR.txt", "Fuzz_TD.txt", "Fuzz_GT.csv", "Fuzz_TL.csv"];
pub const FREIBURG_FILES: &[&str] = &["sensor_data.dat", "world.dat"];

pub fn plaza(data: &[u8]) {
    read_set(data, PLAZA_FILES, Format::Plaza);
}

pub fn utias(data: &[u8]) {
    read_set(data, io::utias::FILES, Format::Utias);
}

pub fn freiburg(data: &[u8]) {
    read_set(data, FREIBURG_FILES, Format::Freiburg);
}

/// Problems larger than this are not solved (the target is about the solver's paths, not its speed).
pub const SOLVE_MAX_VARIABLES: usize = 64;
pub const SOLVE_MAX_FACTORS: usize = 256;
/// Iterations per algorithm.
pub const SOLVE_ITERATIONS: usize = 8;

/// Solver options from one byte: bits 0–1 the robust kernel for all factors (none, Huber, Cauchy, Tukey),
/// bit 2 identity LM damping, bit 3 `refine`, bit 4 the Schur linear solver.
pub fn solve_options(b: u8, algorithm: Algorithm) -> Options {
    let kernel = match b & 3 {
        1 => Some(RobustKernel::Huber(1.0)),
        2 => Some(RobustKernel::Cauchy(1.0)),
        3 => Some(RobustKernel::Tukey(4.685)),
        _ => None,
    };
    let base = Options::for_algorithm(algorithm);
    Options {
        max_iterations: SOLVE_ITERATIONS,
        robust: RobustConfig {
            rules: kernel
                .map(|k| vec![(Selector::All, k)])
                .unwrap_or_default(),
            ..RobustConfig::default()
        },
        lm: LmOptions {
            damping: if b & 4 != 0 {
                LmDamping::Identity
            } else {
                LmDamping::Marquardt
            },
            ..base.lm.clone()
        },
        linear_solver: if b & 16 != 0 {
            LinearSolver::Schur
        } else {
            base.linear_solver
        },
        refine: b & 8 != 0,
        ..base
    }
}

pub fn solve_g2o(data: &[u8]) {
    let Some((&opt, rest)) = data.split_first() else {
        return;
    };
    let Ok((problem, _)) =
        io::g2o::parse_str(&text(rest), Path::new("fuzz.g2o"), &ReadOptions::default())
    else {
        return;
    };
    let vars = problem.num_poses() + problem.num_landmarks();
    if vars > SOLVE_MAX_VARIABLES || problem.factors.len() > SOLVE_MAX_FACTORS {
        return;
    }
    for algorithm in [
        Algorithm::GaussNewton,
        Algorithm::LevenbergMarquardt,
        Algorithm::Dogleg,
        Algorithm::Graphslam,
    ] {
        let _ = solve::solve(&problem, &solve_options(opt, algorithm));
    }
}
