//! Machinery shared by the writers: ids to write and one formatted line per record (floats in their
//! shortest round-trip form, so write → read gives the same numbers).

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

/// `tag` then each field: integers in decimal, floats as [`push_f64`] writes them.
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
    // One line is assembled, then written once: the writer's per-call cost is paid per line, not per field.
    let mut line = Vec::with_capacity(tag.len() + 24 * (ints.len() + nums.len()) + 1);
    line.extend_from_slice(tag.as_bytes());
    let mut int_text = itoa::Buffer::new();
    for &i in ints {
        line.push(b' ');
        line.extend_from_slice(int_text.format(i).as_bytes());
    }
    let mut float_text = zmij::Buffer::new();
    for &x in nums {
        line.push(b' ');
        push_f64(&mut line, &mut float_text, x);
    }
    line.push(b'\n');
    w.write_all(&line)
}

/// A finite `x` as the shortest decimal that parses back to the same bits, in the form of Rust's `{}`: no
/// exponent and no `.0` on whole numbers (`1`, `-0`, `0.00001`, `1e16` as `10000000000000000`).
///
/// The digits come from `zmij` (Schubfach), about five times faster than the standard library's formatting,
/// which made most of a large file's writing time (10⁶ poses: 1.5·10⁷ numbers). The two differ only where
/// two shortest decimals lie equally close to `x`, which needs an `x` whose exact decimal ends one digit
/// past the shortest (few binary digits after its point; in 6·10⁷ pseudo-random numbers only above
/// 7·10¹¹): `zmij` takes the even last digit, the standard library the upper. Both parse back to `x`.
/// Numbers that `zmij` writes with an exponent (below 10⁻⁵ and from 10¹⁶) are left to the standard
/// library, whose form has none.
pub(crate) fn push_f64(out: &mut Vec<u8>, text: &mut zmij::Buffer, x: f64) {
    let s = text.format_finite(x);
    if s.bytes().any(|b| b == b'e') {
        use std::io::Write as _;
        // Writing to a Vec cannot fail.
        let _ = write!(out, "{x}");
    } else {
        out.extend_from_slice(s.strip_suffix(".0").unwrap_or(s).as_bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text(x: f64) -> String {
        let mut out = Vec::new();
        push_f64(&mut out, &mut zmij::Buffer::new(), x);
        String::from_utf8(out).unwrap()
    }

    #[test]
    fn floats_are_written_as_rust_writes_them_and_read_back_to_the_same_bits() {
        for x in [
            0.0,
            -0.0,
            1.0,
            -2.0,
            0.1,
            0.3,
            1e-5,
            1.5e-6,
            1e-7,
            5e-324,
            123456.789,
            1e15,
            1e16,
            12345678901234567.0,
            2.5e22,
            -1.7976931348623157e308,
            std::f64::consts::PI,
        ] {
            assert_eq!(text(x), format!("{x}"), "{x:e}");
        }
        // Pseudo-random bit patterns and the magnitudes of poses and information entries.
        let mut r = 0x9E37_79B9_7F4A_7C15_u64;
        for k in 0..200_000 {
            r ^= r << 13;
            r ^= r >> 7;
            r ^= r << 17;
            let x = match k % 3 {
                0 => f64::from_bits(r),
                1 => (r >> 11) as f64 / (1u64 << 53) as f64 * 2000.0 - 1000.0,
                _ => ((r % 2_000_000) as f64 - 1e6) / 1000.0,
            };
            if !x.is_finite() {
                continue;
            }
            let t = text(x);
            assert_eq!(t.parse::<f64>().unwrap().to_bits(), x.to_bits(), "{t}");
            assert!(!t.contains('e') && !t.ends_with(".0"), "{t}");
            if x.abs() < 1e11 {
                // Ties (where the two may differ) were not met below 7·10¹¹ in 6·10⁷ such numbers.
                assert_eq!(t, format!("{x}"));
            }
        }
    }

    #[test]
    fn a_line_holds_the_tag_the_ids_and_the_numbers() {
        let mut out = Vec::new();
        write_line(&mut out, "EDGE_SE2", &[3, -4], &[1.0, -0.25, 1e-7]).unwrap();
        assert_eq!(out, b"EDGE_SE2 3 -4 1 -0.25 0.0000001\n");
        let err = write_line(&mut out, "VERTEX_XY", &[1], &[f64::NAN]).unwrap_err();
        assert!(
            err.to_string()
                .contains("cannot write NaN in a VERTEX_XY line")
        );
    }
}
