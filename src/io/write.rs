//! Machinery shared by the writers: ids to write and one formatted line per record (floats in
//! Rust's shortest round-trip form, so write → read gives the same numbers).

use super::*;

/// The ids to write: the problem's own when complete and unique across both kinds (always so for a problem
/// read from a file), else poses `0..n` and landmarks `n..n+m`.
pub(crate) fn write_ids(problem: &Problem) -> (Vec<i64>, Vec<i64>) {
    let (n, m) = (problem.num_poses(), problem.num_landmarks());
    if problem.pose_ids.len() == n && problem.landmark_ids.len() == m {
        let mut all: Vec<i64> = problem
            .pose_ids
            .iter()
            .chain(&problem.landmark_ids)
            .copied()
            .collect();
        all.sort_unstable();
        if all.windows(2).all(|w| w[0] != w[1]) {
            return (problem.pose_ids.clone(), problem.landmark_ids.clone());
        }
    }
    (
        (0..n as i64).collect(),
        (n as i64..(n + m) as i64).collect(),
    )
}

pub(crate) fn invalid(msg: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidInput, msg)
}

/// `tag` then each field with Rust's `{}` (the shortest text that parses back to the same bits).
pub(crate) fn write_line<W: Write>(
    w: &mut W,
    tag: &str,
    ints: &[i64],
    nums: &[f64],
) -> std::io::Result<()> {
    if let Some(x) = nums.iter().find(|x| !x.is_finite()) {
        // The readers refuse NaN and infinity, so such a file would not read back.
        return Err(invalid(format!("cannot write {x} in a {tag} line")));
    }
    w.write_all(tag.as_bytes())?;
    for i in ints {
        write!(w, " {i}")?;
    }
    for x in nums {
        write!(w, " {x}")?;
    }
    w.write_all(b"\n")
}
