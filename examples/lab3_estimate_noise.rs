//! lab3 with its default (wrong) motion noise and `--estimate-noise`, seed by seed, beside the hand-tuned
//! run (the true noise typed in): convergence, position MAE, and the estimated covariance scales beside the
//! true ones. `bench/estimate-noise.sh` runs it; docs/LAB.md has the table.
//!
//! ```sh
//! cargo run --release --example lab3_estimate_noise -- [FIRST_SEED] [LAST_SEED]
//! ```

use graphslam::lab::{self, LabCase, LabRun};
use graphslam::sim::{self, World};

fn position_mae(run: &LabRun) -> f64 {
    run.errors
        .as_ref()
        .map_or(f64::NAN, |e| 0.5 * (e.mae[0] + e.mae[1]))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let arg = |i: usize, d: u64| -> Result<u64, String> {
        std::env::args().nth(i).map_or(Ok(d), |s| {
            s.parse().map_err(|_| format!("'{s}' is not a seed"))
        })
    };
    let (first, last) = (arg(1, 1)?, arg(2, 20)?);
    // The true covariance scales: (σ_true / σ_assumed)² per component.
    let spec = sim::spec(World::Lab3);
    let ratio = |t: f64, a: f64| (t / a).powi(2);
    let truth: Vec<f64> = (0..3)
        .map(|c| ratio(spec.true_noise.motion[c], spec.assumed_noise.motion[c]))
        .chain((0..2).map(|c| {
            ratio(
                spec.true_noise.measurement[c],
                spec.assumed_noise.measurement[c],
            )
        }))
        .collect();
    println!(
        "| seed | rounds | settled | converged (default / estimated / tuned) | iterations | position MAE default m | estimated m | tuned m | estimated / tuned | scale x | scale y | scale θ | scale range | scale bearing |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    println!(
        "| true | | | | | | | | | {:.4} | {:.4} | {:.4} | {:.3} | {:.3} |",
        truth[0], truth[1], truth[2], truth[3], truth[4]
    );
    let (mut sum_e, mut sum_t, mut all_converged, mut within) = (0.0, 0.0, true, 0);
    let mut sums = [0.0; 5];
    let n = (last + 1).saturating_sub(first);
    let mut worst: f64 = 0.0;
    for seed in first..=last {
        let default = lab::run_case(&LabCase::new(World::Lab3, seed))?;
        let est = lab::run_case(&LabCase::estimated(World::Lab3, seed))?;
        let tuned = lab::run_case(&LabCase::tuned(World::Lab3, seed))?;
        let report = est.noise_estimate.as_ref().ok_or("no noise estimate")?;
        let scale = |kind: &str, c: usize| {
            report
                .groups
                .iter()
                .find(|g| g.kind == kind && g.component == Some(c))
                .map_or(f64::NAN, |g| g.scale)
        };
        let scales = [
            scale("odometry", 0),
            scale("odometry", 1),
            scale("odometry", 2),
            scale("range-bearing", 0),
            scale("range-bearing", 1),
        ];
        for (s, v) in sums.iter_mut().zip(scales) {
            *s += v;
        }
        let (d, e, t) = (
            position_mae(&default),
            position_mae(&est),
            position_mae(&tuned),
        );
        let r = e / t;
        worst = worst.max(r);
        within += usize::from(r <= 1.2);
        sum_e += e;
        sum_t += t;
        let conv = est.solution.summary.converged;
        all_converged &= conv;
        let yn = |b: bool| if b { "yes" } else { "no" };
        println!(
            "| {seed} | {} | {} | {} / {} / {} | {} | {d:.3} | {e:.3} | {t:.3} | {r:.2} | {:.4} | {:.4} | {:.4} | {:.3} | {:.3} |",
            report.rounds,
            yn(report.settled),
            yn(default.solution.summary.converged),
            yn(conv),
            yn(tuned.solution.summary.converged),
            est.solution.summary.iterations,
            scales[0],
            scales[1],
            scales[2],
            scales[3],
            scales[4],
        );
    }
    let k = n as f64;
    println!(
        "| mean | | | | | | {:.3} | {:.3} | {:.2} | {:.4} | {:.4} | {:.4} | {:.3} | {:.3} |",
        sum_e / k,
        sum_t / k,
        sum_e / sum_t,
        sums[0] / k,
        sums[1] / k,
        sums[2] / k,
        sums[3] / k,
        sums[4] / k
    );
    println!(
        "\nseeds {first}–{last}: estimated runs converged: {}; within 20 % of the tuned MAE: {within} of {n}; \
         worst ratio {worst:.2}; mean MAE estimated / tuned {:.3}",
        if all_converged { "all" } else { "NOT all" },
        sum_e / sum_t
    );
    Ok(())
}
