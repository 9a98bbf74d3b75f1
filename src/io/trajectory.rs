//! Trajectory files for trajectory-evaluation tools (evo's `evo_ape`, `evo_rpe`, `evo_traj`): the poses of an
//! estimate or of the ground truth, one line each, in time order.
//!
//! ```text
//! TUM    t x y z qx qy qz qw          z = 0, q = (0, 0, sin(θ/2), cos(θ/2)): a rotation by θ about z
//! KITTI  r11 r12 r13 x r21 r22 r23 y r31 r32 r33 z    the 3×4 matrix [R | t], R = Rz(θ), z = 0, no time
//! CSV    time,x,y,theta               with a header line
//! ```
//!
//! The time is the pose's time where the data carry one ([`Problem::pose_times`]: Plaza, UTIAS) and the pose's
//! index otherwise, so an estimate and its truth written from one problem pair line by line in evo's
//! timestamp association. Numbers are written with Rust's shortest round-trip formatting, so a file read back
//! gives the same `f64` (an ATE computed from the files equals the one computed in memory).
//!
//! A pose without a truth is left out of the truth file. KITTI lines carry no time, so a tool pairs them by
//! position: with [`Selection::WithTruth`] both files hold only the poses that have a truth.

use crate::geometry::Pose2;
use crate::graph::Problem;
use std::io::{self, Write};
use std::path::Path;

/// A trajectory file's layout, chosen by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrajectoryFormat {
    /// `t x y z qx qy qz qw`, space-separated, no header.
    Tum,
    /// The 12 entries of the 3×4 `[R | t]`, row-major, space-separated; no time.
    Kitti,
    /// `time,x,y,theta` after a header line (θ in radians).
    Csv,
}

impl TrajectoryFormat {
    /// By extension: `.tum`, `.kitti` or `.csv` (any case); `None` otherwise.
    pub fn from_path(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "tum" => Some(Self::Tum),
            "kitti" => Some(Self::Kitti),
            "csv" => Some(Self::Csv),
            _ => None,
        }
    }
}

/// Which poses a file holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Selection {
    /// Every pose given.
    All,
    /// Only the poses whose ground truth is known (KITTI files that must pair with a truth file).
    WithTruth,
}

/// The time of pose `i`: its recorded time, or its index.
pub fn pose_time(problem: &Problem, i: usize) -> f64 {
    problem.pose_times.get(i).copied().unwrap_or(i as f64)
}

/// Write `poses` (index `i` is pose `i` of `problem`; `None` entries are left out) to `w`.
pub fn write_trajectory<W: Write>(
    w: &mut W,
    problem: &Problem,
    poses: &[Option<Pose2>],
    format: TrajectoryFormat,
    selection: Selection,
) -> io::Result<()> {
    let truth = problem.truth.as_ref().map(|t| t.poses.as_slice());
    if format == TrajectoryFormat::Csv {
        writeln!(w, "time,x,y,theta")?;
    }
    for (i, p) in poses.iter().enumerate() {
        let Some(p) = p else { continue };
        if selection == Selection::WithTruth
            && !truth.is_some_and(|t| t.get(i).is_some_and(Option::is_some))
        {
            continue;
        }
        let t = pose_time(problem, i);
        let (s, c) = p.theta.sin_cos();
        match format {
            TrajectoryFormat::Tum => {
                let (qz, qw) = (p.theta / 2.0).sin_cos();
                writeln!(w, "{t} {} {} 0 0 0 {qz} {qw}", p.x, p.y)?
            }
            TrajectoryFormat::Kitti => {
                writeln!(w, "{c} {} 0 {} {s} {c} 0 {} 0 0 1 0", -s, p.x, p.y)?
            }
            TrajectoryFormat::Csv => writeln!(w, "{t},{},{},{}", p.x, p.y, p.theta)?,
        }
    }
    Ok(())
}

/// [`write_trajectory`] to `path` (atomically, through [`crate::output`]), the format by its extension.
pub fn write_trajectory_path(
    path: &Path,
    problem: &Problem,
    poses: &[Option<Pose2>],
    selection: Selection,
) -> io::Result<()> {
    let format = TrajectoryFormat::from_path(path).ok_or_else(|| {
        io::Error::new(
            io::ErrorKind::InvalidInput,
            "a trajectory file must end in .tum, .kitti or .csv",
        )
    })?;
    crate::output::write_file(path, |w| {
        write_trajectory(w, problem, poses, format, selection)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::{GroundTruth, Values};

    fn problem() -> Problem {
        Problem {
            initial: Values {
                poses: vec![Pose2::new(0.0, 0.0, 0.0), Pose2::new(1.0, 2.0, 0.5)],
                ..Values::default()
            },
            truth: Some(GroundTruth {
                poses: vec![None, Some(Pose2::new(1.0, 2.0, 0.5))],
                landmarks: vec![],
            }),
            ..Problem::default()
        }
    }

    fn text(p: &Problem, f: TrajectoryFormat, sel: Selection) -> String {
        let poses: Vec<Option<Pose2>> = p.initial.poses.iter().copied().map(Some).collect();
        let mut out = Vec::new();
        write_trajectory(&mut out, p, &poses, f, sel).unwrap();
        String::from_utf8(out).unwrap()
    }

    #[test]
    fn tum_quaternion_is_a_rotation_about_z() {
        let t = text(&problem(), TrajectoryFormat::Tum, Selection::All);
        let rows: Vec<Vec<f64>> = t
            .lines()
            .map(|l| l.split(' ').map(|v| v.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1][..3], [1.0, 1.0, 2.0]);
        // 2·atan2(qz, qw) gives the heading back.
        assert!((2.0 * rows[1][6].atan2(rows[1][7]) - 0.5).abs() < 1e-15);
        assert!((rows[1][6].hypot(rows[1][7]) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn times_where_known_index_otherwise_and_truth_selection() {
        let mut p = problem();
        let csv = text(&p, TrajectoryFormat::Csv, Selection::All);
        assert_eq!(csv, "time,x,y,theta\n0,0,0,0\n1,1,2,0.5\n");
        p.pose_times = vec![10.25, 10.5];
        let csv = text(&p, TrajectoryFormat::Csv, Selection::WithTruth);
        assert_eq!(csv, "time,x,y,theta\n10.5,1,2,0.5\n");
        let kitti = text(&p, TrajectoryFormat::Kitti, Selection::All);
        let first: Vec<f64> = kitti
            .lines()
            .nth(1)
            .unwrap()
            .split(' ')
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(first.len(), 12);
        assert_eq!((first[3], first[7], first[11]), (1.0, 2.0, 0.0));
        assert!((first[4] - 0.5f64.sin()).abs() < 1e-15 && (first[1] + 0.5f64.sin()).abs() < 1e-15);
    }
}
