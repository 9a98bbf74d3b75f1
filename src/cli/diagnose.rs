//! `graphslam diagnose FILE [solve flags]`: the diagnosis alone (the table, or `--json`).

use super::solve::{SolveArgs, options, prepare};
use super::{CliResult, print_out};
use clap::Args;
use graphslam::diagnose::{self, Diagnosis};
use std::fmt::Write as _;
use std::process::ExitCode;

#[derive(Debug, Args)]
pub struct DiagnoseArgs {
    #[command(flatten)]
    pub solve: SolveArgs,
}

pub fn run(args: DiagnoseArgs) -> CliResult {
    let args = args.solve;
    let problem = prepare(&args)?.problem;
    let d = diagnose::diagnose(&problem, &options(&args, false));
    if args.json {
        print_out(&format!("{}\n", serde_json::to_string(&d)?))?;
    } else {
        print_out(&table(&d))?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The diagnosis as text: the run, χ² per kind, the findings with their fixes, the worst factors.
pub fn table(d: &Diagnosis) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "diagnosis of {}:", d.dataset);
    match &d.error {
        Some(e) => {
            let _ = writeln!(s, "  the solve failed: {e}");
        }
        None => {
            let _ = writeln!(
                s,
                "  {} after {} iterations; χ² {:.6e} over {:.1} degrees of freedom (χ²/dof {:.3}); condition of Ω ≈ {}",
                if d.converged {
                    "converged"
                } else {
                    "NOT converged"
                },
                d.iterations,
                d.chi2,
                d.dof,
                d.chi2 / d.dof,
                d.condition.map_or("?".into(), |c| format!("{c:.2e}"))
            );
            let _ = writeln!(
                s,
                "  {:<16} {:>8} {:>12} {:>14} {:>12} {:>10} {:>10}",
                "kind", "factors", "dof", "chi2", "chi2/dof", "tail", "σ scale"
            );
            for k in &d.kinds {
                let _ = writeln!(
                    s,
                    "  {:<16} {:>8} {:>12.1} {:>14.6e} {:>12.4e} {:>10.2} {:>10}",
                    k.kind,
                    k.factors,
                    k.dof,
                    k.chi2,
                    k.ratio,
                    k.tail,
                    k.sigma_scale.map_or("-".into(), |v| format!("{v:.4}"))
                );
            }
        }
    }
    if d.findings.is_empty() {
        let _ = writeln!(s, "  no findings: the run looks healthy");
    }
    for f in &d.findings {
        let _ = writeln!(s, "  [{}] {}", f.code, f.message);
        if let Some(fix) = &f.fix {
            let _ = writeln!(s, "      try: {fix}");
        }
    }
    let list = |s: &mut String, title: &str, v: &[diagnose::FactorNote]| {
        if v.is_empty() {
            return;
        }
        let _ = writeln!(s, "  {title}:");
        for n in v.iter().take(20) {
            let ids: Vec<String> = n.ids.iter().map(|i| i.to_string()).collect();
            let _ = writeln!(
                s,
                "    factor {:>6} {:<14} ids {:<14} χ² {:>12.4e} ({:>9.1}× its kind's median) {}",
                n.factor,
                n.kind,
                ids.join(","),
                n.chi2,
                n.relative,
                n.place.as_deref().unwrap_or("")
            );
        }
        if v.len() > 20 {
            let _ = writeln!(s, "    … and {} more", v.len() - 20);
        }
    };
    list(&mut s, "suspect factors (outliers)", &d.suspects);
    list(&mut s, "worst factors", &d.worst);
    s
}
