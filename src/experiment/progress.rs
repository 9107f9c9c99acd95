//! A progress line on stderr for long work: a bar redrawn in place on a terminal; on a pipe
//! or a log file, a plain line every tenth of the work, so logs stay short. The same plain
//! lines can also go to a log file (a run's train.log), quiet or not.

use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

pub struct Progress {
    label: String,
    total: u64,
    first: u64,
    started: Instant,
    last_draw: Option<Instant>,
    last_logged_tenth: u64,
    /// When the first unit after `first` was done, and how many were done then: the time
    /// left is estimated from the units after it (the first one of a training run includes
    /// the pipelines' compilation, tens of seconds on a CPU).
    first_unit: Option<(Instant, u64)>,
    terminal: bool,
    quiet: bool,
    log: Option<std::fs::File>,
}

/// "1h02m", "3m05s", "12s".
pub fn duration(d: Duration) -> String {
    let s = d.as_secs();
    if s >= 3600 {
        format!("{}h{:02}m", s / 3600, s % 3600 / 60)
    } else if s >= 60 {
        format!("{}m{:02}s", s / 60, s % 60)
    } else {
        format!("{s}s")
    }
}

impl Progress {
    /// Work from `first` (a resumed run starts past 0) to `total` units.
    pub fn new(label: &str, first: u64, total: u64, quiet: bool) -> Progress {
        Progress {
            label: label.to_string(),
            total,
            first,
            started: Instant::now(),
            last_draw: None,
            last_logged_tenth: first * 10 / total.max(1),
            first_unit: None,
            terminal: std::io::stderr().is_terminal(),
            quiet,
            log: None,
        }
    }

    /// Also appends the plain progress lines and messages to `path`.
    pub fn log_to(mut self, path: &std::path::Path) -> crate::Result<Progress> {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| crate::error::input_err(path, None, format!("cannot open the log: {e}")))?;
        self.log = Some(file);
        Ok(self)
    }

    /// A line for the log file only (what the caller reports in its own way on screen).
    /// The work's new end (a run whose budget shortened it).
    pub fn set_total(&mut self, total: u64) {
        self.total = total;
        self.last_logged_tenth = self.last_logged_tenth.min(10);
    }

    pub fn log_only(&mut self, line: &str) {
        self.log_line(line);
    }

    fn log_line(&mut self, line: &str) {
        if let Some(f) = &mut self.log {
            let _ = writeln!(f, "{line}");
        }
    }

    /// The estimated time left after `done` units, from the pace after the first unit.
    pub fn time_left(&self, done: u64) -> Option<Duration> {
        let (at, units) = self.first_unit?;
        let worked = done.saturating_sub(units);
        (worked > 0).then(|| at.elapsed().mul_f64((self.total.saturating_sub(done)) as f64 / worked as f64))
    }

    /// Reports `done` units, with `detail` (loss, speed ...) after the bar.
    pub fn update(&mut self, done: u64, detail: &str) {
        if self.first_unit.is_none() && done > self.first {
            self.first_unit = Some((Instant::now(), done));
        }
        if self.quiet && self.log.is_none() {
            return;
        }
        let left = self.time_left(done).map(duration).unwrap_or_else(|| "?".into());
        let line = format!("{} {done}/{} {} {detail}  {} elapsed, {left} left", self.label, self.total, self.bar(done), duration(self.started.elapsed()));
        let tenth = done * 10 / self.total.max(1);
        let log_now = tenth > self.last_logged_tenth || done == self.total;
        if log_now {
            self.last_logged_tenth = tenth;
            self.log_line(&line);
        }
        if self.quiet {
            return;
        }
        if self.terminal {
            if self.last_draw.is_some_and(|t| t.elapsed() < Duration::from_millis(200)) && done < self.total {
                return;
            }
            self.last_draw = Some(Instant::now());
            eprint!("\r\x1b[2K{line}");
            let _ = std::io::stderr().flush();
        } else if log_now {
            eprintln!("{line}");
        }
    }

    /// Ends the bar's line (on a terminal) so that what follows starts on its own line.
    pub fn finish(&mut self) {
        if self.terminal && !self.quiet && self.last_draw.is_some() {
            eprintln!();
        }
        self.last_draw = None;
    }

    /// A message on its own line, keeping the bar intact.
    pub fn println(&mut self, msg: &str) {
        self.log_line(msg);
        if self.quiet {
            return;
        }
        if self.terminal && self.last_draw.is_some() {
            eprint!("\r\x1b[2K");
            self.last_draw = None;
        }
        eprintln!("{msg}");
    }

    fn bar(&self, done: u64) -> String {
        const CELLS: u64 = 24;
        let filled = (done.min(self.total) * CELLS / self.total.max(1)) as usize;
        format!("[{}{}]", "#".repeat(filled), ".".repeat(CELLS as usize - filled))
    }
}
