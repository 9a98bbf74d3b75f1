//! How the six noise numbers of an `EDGE2` (or GTSAM `ODOMETRY`) line are read: `--noise-format`.
//!
//! The same six numbers `v₁ … v₆` mean different things in different tools' files. GTSAM's `load2D` knows
//! four layouts (its `NoiseFormat`) and, by default, guesses between two of them from where the zeros are;
//! graphslam offers the same four and the same guess:
//!
//! | format | matrix | layout of `v₁ … v₆` |
//! |---|---|---|
//! | `toro` | information | TORO's order `I11 I12 I22 I33 I13 I23` (TORO's own files; our default for them) |
//! | `graph` | covariance | TORO's order `C11 C12 C22 C33 C13 C23` (our default for GTSAM `EDGE2`) |
//! | `g2o` | information | row by row `I11 I12 I13 I22 I23 I33` |
//! | `cov` | covariance | row by row `C11 C12 C13 C22 C23 C33` (our default for GTSAM `ODOMETRY`) |
//!
//! `auto` is GTSAM's rule, line by line: `v₁ 0 v₃ v₄ 0 0` with `v₁, v₃, v₄ ≠ 0` is `graph`, `v₁ 0 0 v₄ 0 v₆`
//! with `v₁, v₄, v₆ ≠ 0` is `cov`, anything else cannot be decided (an error that names the rule). Note that
//! under this rule a diagonal TORO information `a 0 b c 0 0` reads as a covariance, as GTSAM reads it; and
//! GTSAM's own `w20000.txt` (`3.16228 0 0 3.16228 0 5`) is `cov`: σx = σy = 1.78 m, σθ = 2.24 rad.

use super::{ReadError, Record};
use crate::factors::Information;

/// The layout of an edge's six noise numbers ([module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoiseFormat {
    /// Information in TORO's order.
    Toro,
    /// Covariance in TORO's order (GTSAM's "GRAPH").
    Graph,
    /// Information row by row (g2o's order).
    G2o,
    /// Covariance row by row (GTSAM's "COV").
    Cov,
    /// GTSAM's guess per line: `graph` or `cov` from the zero pattern.
    Auto,
}

impl NoiseFormat {
    /// Every layout: `toro`, `graph`, `g2o`, `cov`, `auto`.
    pub const ALL: [NoiseFormat; 5] = [
        NoiseFormat::Toro,
        NoiseFormat::Graph,
        NoiseFormat::G2o,
        NoiseFormat::Cov,
        NoiseFormat::Auto,
    ];

    /// The layout's name as `--noise-format` takes it: `toro`, `graph`, `g2o`, `cov` or `auto`.
    pub fn name(self) -> &'static str {
        match self {
            NoiseFormat::Toro => "toro",
            NoiseFormat::Graph => "graph",
            NoiseFormat::G2o => "g2o",
            NoiseFormat::Cov => "cov",
            NoiseFormat::Auto => "auto",
        }
    }

    /// The layout with this [`NoiseFormat::name`]; `None` for an unknown name.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == s)
    }

    /// GTSAM's guess for `v` (`None`: neither pattern).
    pub fn guess(v: &[f64; 6]) -> Option<NoiseFormat> {
        let nz = v.map(|x| x != 0.0);
        match nz {
            [true, false, true, true, false, false] => Some(NoiseFormat::Graph),
            [true, false, false, true, false, true] => Some(NoiseFormat::Cov),
            _ => None,
        }
    }

    /// Whether the numbers are a covariance (else an information matrix), and the upper triangle in our
    /// order `m11 m12 m13 m22 m23 m33`.
    fn layout(self, v: &[f64; 6]) -> (bool, [f64; 6]) {
        let toro = [v[0], v[1], v[4], v[2], v[5], v[3]];
        match self {
            NoiseFormat::Toro => (false, toro),
            NoiseFormat::Graph => (true, toro),
            NoiseFormat::G2o => (false, *v),
            NoiseFormat::Cov | NoiseFormat::Auto => (true, *v),
        }
    }

    /// How the entries are named in an error message.
    fn order(self) -> &'static str {
        match self {
            NoiseFormat::Toro => "I11 I12 I22 I33 I13 I23, TORO's order (--noise-format toro)",
            NoiseFormat::Graph => {
                "C11 C12 C22 C33 C13 C23, TORO's order of a covariance (--noise-format graph)"
            }
            NoiseFormat::G2o => "I11 I12 I13 I22 I23 I33, row by row (--noise-format g2o)",
            NoiseFormat::Cov | NoiseFormat::Auto => {
                "C11 C12 C13 C22 C23 C33, row by row of a covariance (--noise-format cov)"
            }
        }
    }
}

/// The information matrix of the six numbers `v` of record `r` read as `format`; `field` names them in
/// errors. Under `auto` a line that fits neither of GTSAM's patterns is an error naming the rule.
pub(crate) fn information(
    r: &Record,
    v: [f64; 6],
    format: NoiseFormat,
    field: &'static str,
) -> Result<Information, ReadError> {
    let format = match format {
        NoiseFormat::Auto => NoiseFormat::guess(&v).ok_or_else(|| {
            r.err(
                field,
                format!(
                    "--noise-format auto cannot tell the layout of {v:?}: GTSAM's rule knows `v1 0 v3 v4 0 0` \
                     (graph: a covariance in TORO's order) and `v1 0 0 v4 0 v6` (cov: a covariance row by \
                     row); name the format with --noise-format toro|graph|g2o|cov"
                ),
            )
        })?,
        f => f,
    };
    let (covariance, upper) = format.layout(&v);
    if covariance {
        let [c11, c12, c13, c22, c23, c33] = upper;
        let cov = [[c11, c12, c13], [c12, c22, c23], [c13, c23, c33]];
        let info = Information::from_covariance(3, cov)
            .map_err(|e| r.err(field, super::covariance_error(e, format.order())))?;
        r.bounded_info(info, field)
    } else {
        r.info(Information::from_upper3(upper), format.order())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gtsams_guess_follows_the_zero_pattern() {
        assert_eq!(
            NoiseFormat::guess(&[3.16228, 0.0, 0.0, 3.16228, 0.0, 5.0]),
            Some(NoiseFormat::Cov)
        );
        assert_eq!(
            NoiseFormat::guess(&[1.0, 0.0, 1.0, 1.0, 0.0, 0.0]),
            Some(NoiseFormat::Graph)
        );
        assert_eq!(NoiseFormat::guess(&[1.0, 0.1, 1.0, 1.0, 0.0, 0.0]), None);
        assert_eq!(NoiseFormat::guess(&[0.0; 6]), None);
        for f in NoiseFormat::ALL {
            assert_eq!(NoiseFormat::parse(f.name()), Some(f));
        }
    }

    #[test]
    fn the_four_layouts_put_each_number_in_its_place() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        assert_eq!(
            NoiseFormat::Toro.layout(&v),
            (false, [1.0, 2.0, 5.0, 3.0, 6.0, 4.0])
        );
        assert_eq!(
            NoiseFormat::Graph.layout(&v),
            (true, [1.0, 2.0, 5.0, 3.0, 6.0, 4.0])
        );
        assert_eq!(NoiseFormat::G2o.layout(&v), (false, v));
        assert_eq!(NoiseFormat::Cov.layout(&v), (true, v));
    }
}
