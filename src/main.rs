//! The `graphslam` command line: parse flags, call the library, print.

mod cli;

use std::io::Write;
use std::process::ExitCode;

fn main() -> ExitCode {
    fix_mmap_threshold();
    match cli::run() {
        Ok(code) => code,
        Err(e) => {
            // A reader that went away (`graphslam demo --json | head`) is not an error: stop quietly, as
            // Unix tools do.
            if e.downcast_ref::<cli::StdoutError>()
                .is_some_and(|s| s.0.kind() == std::io::ErrorKind::BrokenPipe)
            {
                return ExitCode::SUCCESS;
            }
            let usage = e.downcast_ref::<cli::UsageError>().is_some();
            let code = if usage || e.downcast_ref::<graphslam::output::Overwrite>().is_some() {
                2
            } else {
                1
            };
            // Nowhere left to report a failing stderr.
            let _ = writeln!(std::io::stderr(), "error: {e}");
            ExitCode::from(code)
        }
    }
}

/// glibc raises its mmap threshold each time a large block is freed, up to 32 MiB, so that after the reader's
/// and the analysis' temporary arrays the solver's vectors come from the heap, whose freed space stays
/// resident. A fixed threshold keeps larger blocks mapped and returned when freed: about 6 % less peak memory
/// on a 10⁶-edge chain (docs/BENCHMARKS.md, "Memory"). It is 4 MiB, not glibc's initial 128 KiB: below
/// that, each iteration's vectors of a problem with more than 16 000 unknowns (a step, a trial estimate,
/// the diagonal) were mapped afresh and faulted in page by page, 200 faults per iteration on Victoria Park,
/// a tenth of its solve. Freed heap space up to 32 MiB stays resident for the next iteration's vectors.
fn fix_mmap_threshold() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt sets allocator parameters; no other thread exists yet.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD);
        libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD);
    }
}

/// Blocks from this size on are mapped on their own ([`fix_mmap_threshold`]).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const MMAP_THRESHOLD: i32 = 4 << 20;

/// Free space at the top of the heap beyond this is returned to the system ([`fix_mmap_threshold`]).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const TRIM_THRESHOLD: i32 = 32 << 20;
