//! The terminal's [`Monitor`]: notes on standard output, a progress bar with rate and ETA
//! on a terminal, and a progress line every 30 s without one (cluster logs).

use crate::monitor::Monitor;
use indicatif::{ProgressBar, ProgressStyle};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Prints notes; shows progress unless quiet.
pub struct Terminal {
    bar: ProgressBar,
    quiet: bool,
    /// Without a terminal: the run's start, the last log line, and the total.
    log: Mutex<Option<Log>>,
}

struct Log {
    start: Instant,
    last: Instant,
    total: u64,
    done_before: u64,
    unit: &'static str,
}

impl Terminal {
    pub fn new(quiet: bool) -> Terminal {
        Terminal {
            bar: ProgressBar::hidden(),
            quiet,
            log: Mutex::new(None),
        }
    }

    fn template(unit: &str) -> String {
        if unit == "samples" {
            "{elapsed_precise} [{bar:30}] {pos}/{len} samples  {per_sec}  ETA {eta}  {msg}".into()
        } else {
            format!("{{elapsed_precise}} [{{bar:30}}] {{pos}}/{{len}} {unit} {{msg}}")
        }
    }
}

fn hms(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

impl Monitor for Terminal {
    fn note(&self, line: &str) {
        self.bar.suspend(|| println!("{line}"));
    }

    fn start(&self, total: u64, done: u64, unit: &'static str) {
        if self.quiet {
            return;
        }
        self.bar.set_length(total);
        self.bar
            .set_draw_target(indicatif::ProgressDrawTarget::stderr());
        self.bar.set_style(
            ProgressStyle::with_template(&Self::template(unit))
                .expect("valid template")
                .progress_chars("=> "),
        );
        self.bar.set_position(done);
        self.bar.reset_eta();
        if self.bar.is_hidden() {
            let now = Instant::now();
            *self.log.lock().unwrap_or_else(|e| e.into_inner()) = Some(Log {
                start: now,
                last: now,
                total,
                done_before: done,
                unit,
            });
        }
    }

    fn progress(&self, done: u64, status: &str) {
        self.bar.set_position(done);
        self.bar.set_message(status.to_string());
        let mut log = self.log.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(l) = log.as_mut() {
            if l.last.elapsed() > Duration::from_secs(30) || done == l.total {
                l.last = Instant::now();
                let rate = (done - l.done_before.min(done)) as f64
                    / l.start.elapsed().as_secs_f64().max(1e-9);
                eprintln!(
                    "{}/{} {}, {rate:.2} {}/s, ETA {}, {status}",
                    done,
                    l.total,
                    l.unit,
                    l.unit,
                    hms((l.total - done.min(l.total)) as f64 / rate.max(1e-9))
                );
            }
        }
    }

    fn tick(&self) {
        self.bar.inc(1);
    }

    fn finish(&self) {
        self.bar.finish();
    }
}
