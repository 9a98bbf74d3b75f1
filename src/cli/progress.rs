//! Progress lines on stderr for work that lasts: reading a large file, a long solve.
//!
//! Nothing is drawn for the first second (short runs stay quiet), nor when stderr is not a terminal or the
//! output is JSON: a [`Ticker`] then does nothing at all. After that a line is redrawn every 100 ms from what
//! the work reports (bytes read, the last iteration's χ²), so it moves even while one iteration is running.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Wait this long before drawing anything.
const DELAY: Duration = Duration::from_secs(1);
const REDRAW: Duration = Duration::from_millis(100);

/// Whether progress may be drawn: stderr is a terminal and stdout is not meant for a program (`--json`).
pub fn wanted(json: bool) -> bool {
    !json && std::io::stderr().is_terminal()
}

/// A progress line drawn by its own thread while the work runs on the caller's.
pub struct Ticker {
    done: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Ticker {
    /// Start: after [`DELAY`], draw a line styled by `template` (indicatif's template keys) with length `len`
    /// (a bar) or none (a spinner), and call `poll` before every redraw to update it. Nothing when `enabled`
    /// is false.
    pub fn start(
        enabled: bool,
        len: Option<u64>,
        template: &'static str,
        poll: impl Fn(&ProgressBar) + Send + 'static,
    ) -> Self {
        let done = Arc::new(AtomicBool::new(false));
        if !enabled {
            return Self { done, thread: None };
        }
        let flag = done.clone();
        let thread = std::thread::spawn(move || {
            let start = Instant::now();
            while start.elapsed() < DELAY {
                if flag.load(Ordering::Acquire) {
                    return;
                }
                std::thread::sleep(REDRAW.min(DELAY.saturating_sub(start.elapsed())));
            }
            let bar = ProgressBar::with_draw_target(len, ProgressDrawTarget::stderr())
                .with_elapsed(start.elapsed());
            if let Ok(style) = ProgressStyle::with_template(template) {
                bar.set_style(style.progress_chars("=> "));
            }
            loop {
                poll(&bar);
                bar.tick();
                if flag.load(Ordering::Acquire) {
                    break;
                }
                std::thread::sleep(REDRAW);
            }
            bar.finish();
        });
        Self {
            done,
            thread: Some(thread),
        }
    }

    /// Stop drawing (the last line stays on the screen) and wait for the drawing thread.
    pub fn stop(mut self) {
        self.finish();
    }

    fn finish(&mut self) {
        self.done.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Ticker {
    fn drop(&mut self) {
        self.finish();
    }
}

/// Progress of reading `path` (a file, or a data set's folder): bytes read by the readers against the
/// size on disk.
pub fn reading(enabled: bool, path: &std::path::Path) -> Ticker {
    let size = if path.is_dir() {
        std::fs::read_dir(path)
            .map(|d| {
                d.filter_map(|e| e.ok()?.metadata().ok())
                    .filter(|m| m.is_file())
                    .map(|m| m.len())
                    .sum()
            })
            .unwrap_or(0)
    } else {
        std::fs::metadata(path).map(|m| m.len()).unwrap_or(0)
    };
    let base = graphslam::io::bytes_read();
    let name = path.display().to_string();
    Ticker::start(
        enabled,
        Some(size.max(1)),
        "reading {msg} [{bar:30}] {binary_bytes}/{binary_total_bytes} {elapsed}",
        move |bar| {
            bar.set_message(name.clone());
            bar.set_position(graphslam::io::bytes_read().saturating_sub(base));
        },
    )
}

/// Progress of a solve: the solver's callback for [`graphslam::solve::Options::progress`] and the line that
/// shows its last iteration.
pub fn solving(enabled: bool, max_iterations: usize) -> (graphslam::solve::Progress, Ticker) {
    let last = Arc::new(Mutex::new(String::from("setting up")));
    let seen = last.clone();
    let callback = graphslam::solve::Progress::new(move |it| {
        if let Ok(mut s) = last.lock() {
            *s = format!(
                "iteration {}/{max_iterations}, chi2 {:.6e}, {:.1} s",
                it.iteration, it.chi2, it.seconds
            );
        }
    });
    let ticker = Ticker::start(
        enabled,
        None,
        "{spinner} solving: {msg} [{elapsed}]",
        move |bar| {
            if let Ok(s) = seen.lock() {
                bar.set_message(s.clone());
            }
        },
    );
    (callback, ticker)
}
