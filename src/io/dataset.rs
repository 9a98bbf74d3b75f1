//! Machinery shared by the GTSAM and data-set readers: companion files, CSV rows, time order, dead-reckoned
//! tracks, and initialisation of the implied vertices.

use super::*;

/// [`Problem::name`] for a file: its stem.
pub(crate) fn file_stem(file: &Path) -> String {
    file.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// A covariance the noise model refused, worded for a covariance (NoiseError speaks of information).
pub(crate) fn covariance_error(e: NoiseError, order: &str) -> String {
    let what = match e {
        NoiseError::NotFinite => {
            "covariance has a non-finite entry or is too small to invert".to_string()
        }
        NoiseError::NotPositiveDefinite(k) => format!(
            "covariance is not symmetric positive definite (leading minor {k} is not positive)"
        ),
        NoiseError::BadSigma(s) => format!("standard deviation {s} is not positive and finite"),
    };
    format!("{what}; entries are {order}")
}

/// A file beside `path` (in the same folder).
pub(crate) fn sibling(path: &Path, name: &str) -> PathBuf {
    match path.parent() {
        Some(d) => d.join(name),
        None => PathBuf::from(name),
    }
}

/// The data rows of a CSV file with a header line: each row's 1-based line number and its fields. The header
/// must name `columns` (case-insensitive, spaces ignored), so a file of another kind is refused at line 1.
pub(crate) fn csv_rows<'t>(
    text: &'t str,
    file: &Path,
    columns: &[&str],
) -> Result<Vec<(usize, Vec<&'t str>)>, ReadError> {
    let mut rows = Vec::new();
    let mut header_seen = false;
    for (n, line) in super::lines(text) {
        let n = n - 1;
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if !header_seen {
            let got: Vec<String> = fields.iter().map(|f| f.to_ascii_lowercase()).collect();
            if got.len() != columns.len() || got.iter().zip(columns).any(|(g, c)| g != c) {
                return Err(ReadError::new(
                    file,
                    n + 1,
                    "header",
                    format!(
                        "expected the header '{}', found '{line}'",
                        columns.join(",")
                    ),
                ));
            }
            header_seen = true;
            continue;
        }
        rows.push((n + 1, fields));
    }
    if !header_seen {
        return Err(ReadError::new(
            file,
            0,
            "",
            format!(
                "file is empty (expected the header '{}')",
                columns.join(",")
            ),
        ));
    }
    Ok(rows)
}

/// Times must not go backwards: `t` on `line` after `prev`.
pub(crate) fn check_time_order(
    rec: &Record,
    field: &str,
    t: f64,
    prev: Option<f64>,
) -> Result<(), ReadError> {
    match prev {
        Some(p) if t < p => Err(rec.err(
            field,
            format!("time {t} is earlier than the previous row's {p}: rows must be in time order"),
        )),
        _ => Ok(()),
    }
}

/// Ground-truth poses by time, for attaching truth to poses made at other times.
#[derive(Debug, Clone, Default)]
pub(crate) struct Track {
    pub times: Vec<f64>,
    pub poses: Vec<Pose2>,
    /// The line of each sample.
    pub lines: Vec<usize>,
}

impl Track {
    /// The pose at `t`, interpolated linearly between the two samples around it (the heading along the
    /// shorter arc); `None` outside the track or where those samples are more than `max_gap` seconds apart.
    pub fn at(&self, t: f64, max_gap: f64) -> Option<Pose2> {
        let n = self.times.len();
        if n == 0 || t < self.times[0] || t > self.times[n - 1] {
            return None;
        }
        let k = self.times.partition_point(|&s| s < t);
        if k < n && self.times[k] == t {
            return Some(self.poses[k]);
        }
        let (a, b) = (k - 1, k);
        let (ta, tb) = (self.times[a], self.times[b]);
        if tb - ta > max_gap {
            return None;
        }
        let s = (t - ta) / (tb - ta);
        let (pa, pb) = (&self.poses[a], &self.poses[b]);
        let dth = crate::geometry::normalize_angle(pb.theta - pa.theta);
        Some(Pose2::new(
            pa.x + s * (pb.x - pa.x),
            pa.y + s * (pb.y - pa.y),
            pa.theta + s * dth,
        ))
    }
}

/// A ground-truth CSV of timed poses (`header` names its four columns: time, x, y, heading), in time order.
pub(crate) fn read_pose_track(
    path: &Path,
    header: &'static [&'static str],
) -> Result<Track, ReadError> {
    let text = read_text(path)?;
    let mut track = Track::default();
    for (ln, fields) in csv_rows(&text, path, header)? {
        let r = Record::with_fields(path, ln, "a ground-truth row", fields, header)?;
        let t = r.num(0)?;
        let [x, y, th] = [r.coordinate(1)?, r.coordinate(2)?, r.coordinate(3)?];
        check_time_order(&r, "time", t, track.times.last().copied())?;
        track.times.push(t);
        track.poses.push(Pose2::new(x, y, th));
        track.lines.push(ln);
    }
    if track.times.is_empty() {
        return Err(ReadError::new(path, 0, "", "file has a header but no rows"));
    }
    Ok(track)
}

/// Declare a data set's ground truth on the builder: each pose's track pose interpolated at its time (file 2
/// of the set), and the true position of every landmark the problem has (file 3, or 2 without a track).
pub(crate) fn declare_truth(
    b: &mut super::builder::Builder,
    track: Option<&Track>,
    times: &[f64],
    names: [&'static str; 3],
    landmarks: Option<&std::collections::BTreeMap<i64, Point2>>,
) {
    let [track_file, landmark_field, landmark_file] = names;
    use crate::factors::VarKind;
    if let Some(g) = track {
        for (k, &t) in times.iter().enumerate() {
            if let Some(p) = g.at(t, 1.0) {
                let at = super::builder::At::new(2, 0, "", track_file);
                b.truth(VarKind::Pose, k as i64, [p.x, p.y, p.theta], at);
            }
        }
    }
    let file = if track.is_some() { 3 } else { 2 };
    for (id, p) in landmarks.into_iter().flatten() {
        if b.has(VarKind::Landmark, *id) {
            let at = super::builder::At::new(file, 0, landmark_field, landmark_file);
            b.truth(VarKind::Landmark, *id, [p.x, p.y, 0.0], at);
        }
    }
}
