//! A progress bar with ETA on stderr for long jobs (`couple`, `settle`),
//! drawn only when stderr is a terminal, so logs and pipes stay clean.

use std::io::IsTerminal;
use std::time::Instant;

/// Redrawn at most five times a second, and at the end.
pub struct Progress {
    on: bool,
    total: usize,
    t0: Instant,
    last: Option<Instant>,
}

impl Progress {
    /// A bar for `total` units of work; off unless `wanted` and stderr is a
    /// terminal.
    pub fn new(wanted: bool, total: usize) -> Self {
        Progress {
            on: wanted && std::io::stderr().is_terminal() && total > 0,
            total,
            t0: Instant::now(),
            last: None,
        }
    }

    /// `done` units finished; `detail` (called only when drawing) says
    /// where the job stands, e.g. the simulated time.
    pub fn tick(&mut self, done: usize, detail: impl FnOnce() -> String) {
        if !self.on
            || self.last.is_some_and(|l| l.elapsed().as_secs_f64() < 0.2) && done < self.total
        {
            return;
        }
        self.last = Some(Instant::now());
        let frac = done as f64 / self.total as f64;
        let elapsed = self.t0.elapsed().as_secs_f64();
        let eta = elapsed / frac.max(1e-12) * (1.0 - frac);
        let width = 30;
        let filled = ((frac * width as f64).round() as usize).min(width);
        eprint!(
            "\r[{}{}] {:5.1} %  {}  ETA {:.0} s ",
            "#".repeat(filled),
            ".".repeat(width - filled),
            100.0 * frac,
            detail(),
            eta
        );
    }

    /// Ends the bar's line.
    pub fn finish(&self) {
        if self.on {
            eprintln!();
        }
    }
}
