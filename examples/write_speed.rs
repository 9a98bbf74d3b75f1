//! How fast a file is written: `g2o::write` of the file's own problem and estimate into memory `RUNS`
//! times, printing the median seconds and MB/s (10⁶ bytes of output). Writing into memory leaves out the
//! disk and `write_file`'s `fsync`, so the figure is the formatter's.
//!
//! ```text
//! cargo run --release --example write_speed -- FILE [RUNS]
//! ```

use graphslam::io::{self, Format, ReadOptions};
use std::path::PathBuf;
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let path = PathBuf::from(args.next().expect("FILE"));
    let runs: usize = args.next().map_or(5, |r| r.parse().expect("RUNS"));
    let problem = io::read_path(&path, Format::Auto, &ReadOptions::default()).expect("read");
    let mut out = Vec::new();
    let mut seconds = Vec::new();
    for run in 0..=runs {
        out.clear();
        let t = Instant::now();
        io::g2o::write(&mut out, &problem, &problem.initial).expect("write");
        let s = t.elapsed().as_secs_f64();
        // The first run grows the buffer to the file's size; it is not counted.
        if run > 0 {
            seconds.push(s);
        }
    }
    seconds.sort_by(f64::total_cmp);
    let median = seconds[seconds.len() / 2];
    let bytes = out.len() as f64;
    println!(
        "{{\"file\":\"{}\",\"bytes\":{bytes},\"runs\":{runs},\"seconds_median\":{median:.4},\"seconds_min\":{:.4},\"mb_per_s\":{:.1}}}",
        path.display(),
        seconds[0],
        bytes / median / 1e6
    );
}
