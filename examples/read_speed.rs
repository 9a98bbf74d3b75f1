//! How fast a file is read: `read_path` (the reader and the problem's construction, as `graphslam solve`
//! does it) `RUNS` times, printing the median seconds and MB/s (10⁶ bytes, the file's size on disk). The
//! first read warms the page cache and is not counted, so the figure is the parser's, not the disk's.
//!
//! ```text
//! cargo run --release --example read_speed -- FILE [RUNS]
//! ```

use graphslam::io::{self, Format, ReadOptions};
use std::path::PathBuf;
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let path = PathBuf::from(args.next().expect("FILE"));
    let runs: usize = args.next().map_or(5, |r| r.parse().expect("RUNS"));
    let bytes = std::fs::metadata(&path).expect("file").len() as f64;
    let mut seconds = Vec::new();
    for run in 0..=runs {
        let t = Instant::now();
        let problem = io::read_path(&path, Format::Auto, &ReadOptions::default()).expect("read");
        let s = t.elapsed().as_secs_f64();
        if run > 0 {
            seconds.push(s);
        }
        std::hint::black_box(&problem);
    }
    seconds.sort_by(f64::total_cmp);
    let median = seconds[seconds.len() / 2];
    println!(
        "{{\"file\":\"{}\",\"bytes\":{bytes},\"runs\":{runs},\"seconds_median\":{median:.4},\"seconds_min\":{:.4},\"mb_per_s\":{:.1}}}",
        path.display(),
        seconds[0],
        bytes / median / 1e6
    );
}
