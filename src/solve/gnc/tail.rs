//! A heavy tail of true loop closures: `--robust auto` widens the closures' threshold through it.
//!
//! TLS's threshold `c̄² = χ²_d(0.999)` trusts the file's information matrices: a Gaussian set of `n`
//! closures leaves about `n / 1000` of them beyond it. Some files' closures have a heavier tail than
//! their stated noise: on the simulated pose graph `simulation-pose-pose.g2o` (1 559 closures) the clean
//! least-squares optimum has 139 closures beyond `χ²_3(0.999)`, spread continuously up to 8.6 times it,
//! and `--robust auto` rejected 126 of them. The false closures of `graphslam corrupt` (random pose pairs,
//! random relative poses within ±10 m and ±π) stand orders of magnitude out instead: at the clean optima
//! of M3500, intel, city10000 and that file, the false closures of 10 % and 50 % corruptions sit at
//! `r = s / c̄²` ≥ 6.9 (intel), 20.6 (M3500), 33 (city10000) and 64, and the true ones at r ≤ 0.09 on the
//! first three.
//!
//! So at `--robust auto`'s answer, the rejected closures are sorted by `r`, and when at least
//! [`TAIL_MIN`] (and [`TAIL_SHARE`] of the closures) lie just beyond the threshold (`1 < r ≤`
//! [`TAIL_WINDOW`]: a Gaussian body leaves about `n · 10⁻³` beyond 1 and next to none beyond 4), the
//! threshold is walked up through them as long as each next `r` is within [`TAIL_GAP`] of the last one
//! reached (from `r = 1`): a continuous tail. The threshold stops at the first gap, and at
//! [`TAIL_MAX_SCALE`] at most (an answer bent by false closures spreads every residual with no gap: there
//! the wider threshold lets the true closures the bend had rejected pull it out). The run is then solved
//! again from its answer with the closures' `c̄²` times the scale found
//! ([`super::super::robust::GncOptions::loop_scale`]), once. Only loop closures: sightings' wrong ids
//! (the lab's, `corrupt --kind sightings`) sit at every distance from their landmark and would form a
//! tail of their own.
//!
//! Measured (docs/BENCHMARKS.md, "A heavy tail of true closures"): on the clean `simulation-pose-pose`
//! 126 → 4 closures rejected; the 108 corrupted files of M3500, intel and city10000 (seeds 1–18) and 152
//! unseen ones never show a tail (at most one rejected closure in the band) and end as before.

use super::thresholds;
use crate::graph::{Problem, Values};
use crate::solve::robust::RobustConfig;

/// The band just beyond the threshold, in `r = s / c̄²`, where a heavy tail shows: `(1, TAIL_WINDOW]`.
pub const TAIL_WINDOW: f64 = 4.0;

/// At least this many rejected closures in the band make a tail.
pub const TAIL_MIN: usize = 10;

/// ... and at least this share of the closures (a Gaussian body leaves 10⁻³ beyond `r = 1`).
pub const TAIL_SHARE: f64 = 0.005;

/// Two rejected closures belong to one continuous tail when the larger `r` is within this factor of the
/// smaller.
pub const TAIL_GAP: f64 = 1.5;

/// The largest scale of the closures' threshold (`c̄` four times wider): a tail still continuous there
/// widens it this far and no further.
pub const TAIL_MAX_SCALE: f64 = 16.0;

/// The scale for the loop closures' `c̄²` at `values` (an answer of `--robust auto` under `robust`), or
/// `None` where the rejected closures show no continuous tail beyond the threshold.
pub fn tail_scale(problem: &Problem, values: &Values, robust: &RobustConfig) -> Option<f64> {
    let options = robust.gnc.unwrap_or_default();
    let c2 = thresholds(problem, &options, &robust.inliers);
    let ratios: Vec<f64> = problem
        .factors
        .iter()
        .enumerate()
        .filter(|&(k, f)| f.is_loop_closure() && !c2[k].is_nan() && !robust.is_known_outlier(k))
        .map(|(k, f)| f.chi2(values) / c2[k])
        .collect();
    scale_of(&ratios)
}

/// [`tail_scale`] over the closures' ratios `r = s / c̄²`.
fn scale_of(ratios: &[f64]) -> Option<f64> {
    let mut beyond: Vec<f64> = ratios.iter().copied().filter(|&r| r > 1.0).collect();
    beyond.sort_by(f64::total_cmp);
    let near = beyond.iter().take_while(|&&r| r <= TAIL_WINDOW).count();
    let needed = TAIL_MIN.max((TAIL_SHARE * ratios.len() as f64).ceil() as usize);
    if near < needed {
        return None;
    }
    let mut reached = 1.0;
    for &r in &beyond {
        if r > reached * TAIL_GAP {
            break;
        }
        reached = r;
        if reached >= TAIL_MAX_SCALE {
            return Some(TAIL_MAX_SCALE);
        }
    }
    // A first rejected closure already beyond the gap: the closures beyond stand apart from the body.
    (reached > 1.0).then_some(reached)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_gaussian_body_with_far_outliers_keeps_its_threshold() {
        // 2 000 closures well inside, two just beyond (a Gaussian set's share), outliers at 20 and more.
        let mut r: Vec<f64> = (0..2000).map(|i| i as f64 / 2500.0).collect();
        r.extend([1.1, 1.3]);
        r.extend((0..500).map(|i| 20.0 + i as f64));
        assert_eq!(scale_of(&r), None);
    }

    #[test]
    fn a_continuous_tail_widens_the_threshold_up_to_its_gap() {
        let mut r: Vec<f64> = (0..1500).map(|i| i as f64 / 1500.0).collect();
        // 60 closures from 1.02 to about 10, each within 5 % of the last, then a gap to the outliers.
        let mut x = 1.02;
        for _ in 0..60 {
            r.push(x);
            x *= 1.04;
        }
        let last = r[r.len() - 1];
        r.extend([64.0, 80.0, 1e4]);
        assert_eq!(scale_of(&r), Some(last));
    }

    #[test]
    fn a_tail_without_a_gap_widens_the_threshold_to_its_limit() {
        // Ratios spread evenly over six decades (an answer bent by false closures): no gap.
        let r: Vec<f64> = (0..3000)
            .map(|i| 10f64.powf(-1.0 + i as f64 / 500.0))
            .collect();
        assert_eq!(scale_of(&r), Some(TAIL_MAX_SCALE));
    }

    #[test]
    fn closures_beyond_a_gap_from_the_threshold_are_no_tail() {
        // Twenty closures in the band, all past 2: they stand apart from the body below 1.
        let mut r: Vec<f64> = (0..1000).map(|i| i as f64 / 1000.0).collect();
        r.extend((0..20).map(|i| 2.0 + 0.05 * i as f64));
        assert_eq!(scale_of(&r), None);
    }

    #[test]
    fn too_few_closures_beyond_the_threshold_make_no_tail() {
        let mut r: Vec<f64> = vec![0.5; 4000];
        // Fifteen in the band, but fewer than half a percent of 4 015 closures.
        r.extend((0..15).map(|i| 1.1 + 0.1 * i as f64));
        assert_eq!(scale_of(&r), None);
    }
}
