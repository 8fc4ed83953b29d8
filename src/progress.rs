//! Progress of a run's frames on stderr: a bar on a terminal; on anything else (a log, CI)
//! plain lines, one when the run starts, one after the first frame and then at most one
//! every [`LINE_INTERVAL`], so a log shows progress too. Both give the time per frame and
//! an estimate of the time left, for the run and, when the caller knows it, for the work
//! that follows (the rest of a comparison).

use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// Least time between two plain progress lines.
pub const LINE_INTERVAL: Duration = Duration::from_secs(10);

/// A duration for people: `850 ms`, `4.2 s`, `1 min 55 s`, `2 h 05 min`.
pub fn human(secs: f64) -> String {
    if !secs.is_finite() || secs < 0.0 {
        return "?".into();
    }
    if secs < 1.0 {
        format!("{:.0} ms", secs * 1e3)
    } else if secs < 60.0 {
        format!("{secs:.1} s")
    } else if secs < 3600.0 {
        let s = secs.round() as u64;
        format!("{} min {:02} s", s / 60, s % 60)
    } else {
        let m = (secs / 60.0).round() as u64;
        format!("{} h {:02} min", m / 60, m % 60)
    }
}

/// Progress over one run's frames.
pub struct Progress {
    label: String,
    bar: Option<indicatif::ProgressBar>,
    plain: bool,
    total: u32,
    done: u32,
    started: Instant,
    frames_started: Option<Instant>,
    last_line: Instant,
    after: Option<f64>,
}

impl Progress {
    /// Progress of a run of `total` frames named `label` (e.g. `play of s.ron`), or none
    /// when `on` is false. `after`: estimated seconds of the work that follows this run
    /// (printed as the time left for the whole), when known.
    pub fn new(on: bool, label: String, total: u32, after: Option<f64>) -> Progress {
        let terminal = on && std::io::stderr().is_terminal();
        let bar = terminal.then(|| {
            let b = indicatif::ProgressBar::new(total as u64);
            b.set_style(
                indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} frames  {elapsed}  {msg}")
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b.set_prefix(label.clone());
            b.set_message("preprocess");
            b.enable_steady_tick(Duration::from_millis(250));
            b
        });
        let plain = on && !terminal;
        if plain {
            eprintln!("{label}: {total} frame{}, preprocessing", if total == 1 { "" } else { "s" });
        }
        let now = Instant::now();
        Progress { label, bar, plain, total, done: 0, started: now, frames_started: None, last_line: now, after }
    }

    /// A line from a long step (the preprocess system starting, a clustering iteration).
    pub fn note(&mut self, line: &str) {
        if let Some(b) = &self.bar {
            b.set_message(line.to_string());
        } else if self.plain && self.last_line.elapsed() >= LINE_INTERVAL {
            eprintln!("{}: {line} ({} so far)", self.label, human(self.started.elapsed().as_secs_f64()));
            self.last_line = Instant::now();
        }
    }

    /// The frames begin (the preprocess is done).
    pub fn frames_begin(&mut self) {
        self.frames_started = Some(Instant::now());
        if let Some(b) = &self.bar {
            b.set_message("frames");
        }
    }

    /// One more frame is done.
    pub fn frame_done(&mut self) {
        self.done += 1;
        let since = self.frames_started.get_or_insert_with(Instant::now).elapsed().as_secs_f64();
        let per_frame = since / self.done.max(1) as f64;
        let left = per_frame * (self.total - self.done.min(self.total)) as f64;
        let whole = self.after.map(|a| format!(", {} left for the whole comparison", human(left + a))).unwrap_or_default();
        let text = format!("{}/frame, {} left{whole}", human(per_frame), human(left));
        if let Some(b) = &self.bar {
            b.inc(1);
            b.set_message(text);
        } else if self.plain && (self.done == 1 || self.done == self.total || self.last_line.elapsed() >= LINE_INTERVAL) {
            eprintln!("{}: frame {}/{}, {text}", self.label, self.done, self.total);
            self.last_line = Instant::now();
        }
    }

    /// The run's frames are done: the bar is cleared.
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
