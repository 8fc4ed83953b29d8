//! Interrupts (Ctrl-C) and what a run leaves behind.
//!
//! The CLI installs a SIGINT handler that calls [`request`]. Runs check [`requested`]
//! between systems and between frames and stop with [`Error::Interrupted`]; no new output
//! file is started once it is set ([`crate::io::write_atomic`]). What is running and what
//! is complete on disk is kept here ([`set_task`], [`set_frames`], [`frame_done`],
//! [`note_complete`]) so the one line printed on an interrupt ([`message`]) can say it.
//!
//! Folders this process created ([`note_created`], called by [`crate::io::create_dir`])
//! that are still empty when it exits are removed by [`remove_empty_folders`], so neither
//! an interrupt nor an error (a missing OBJ, a mismatched light file) leaves an empty
//! output folder behind. Temporary files being written are tracked ([`track_temp`]) so an
//! exit that cannot wait for the run to stop removes them ([`remove_temp_files`]).

use crate::{Error, Result};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

static REQUESTED: AtomicBool = AtomicBool::new(false);
static STATUS: Mutex<Status> = Mutex::new(Status::new());

/// What is running and what is complete on disk, for the interrupt message.
struct Status {
    /// The outer task (e.g. `compare of scenes/x.ron`), set by `compare`.
    outer: Option<String>,
    /// The current run (e.g. `play of scenes/x.ron (variant `default`)`).
    task: Option<String>,
    /// Frames of the current run: where they go, the verb (`written to`, `cached in`),
    /// the first frame, the next frame to finish, the end of the range (exclusive).
    frames: Option<(PathBuf, &'static str, u32, u32, u32)>,
    /// Things finished earlier in this process (e.g. the reference of a comparison).
    complete: Vec<String>,
    /// Folders this process created, in creation order.
    created: Vec<PathBuf>,
    /// Temporary files being written.
    temps: BTreeSet<PathBuf>,
}

impl Status {
    const fn new() -> Self {
        Status { outer: None, task: None, frames: None, complete: Vec::new(), created: Vec::new(), temps: BTreeSet::new() }
    }
}

fn status() -> std::sync::MutexGuard<'static, Status> {
    // A panic while holding the lock leaves data that is still only informative.
    STATUS.lock().unwrap_or_else(|e| e.into_inner())
}

/// Ask the running work to stop (what the SIGINT handler calls).
pub fn request() {
    REQUESTED.store(true, Ordering::SeqCst);
}

/// True once an interrupt was requested.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}

/// `Err(Error::Interrupted)` once an interrupt was requested: the check runs make between
/// steps.
pub fn check() -> Result<()> {
    if requested() {
        Err(Error::Interrupted)
    } else {
        Ok(())
    }
}

/// Name the outer task (`compare` sets it; `None` clears it).
pub fn set_outer(what: Option<String>) {
    status().outer = what;
}

/// Name the current run and forget the frames of the previous one.
pub fn set_task(what: String) {
    let mut s = status();
    s.task = Some(what);
    s.frames = None;
}

/// The current run's frames `range` go to `dir` (`verb`: `written to`, `cached in`).
pub fn set_frames(dir: &Path, verb: &'static str, range: std::ops::Range<u32>) {
    status().frames = Some((dir.to_path_buf(), verb, range.start, range.start, range.end));
}

/// Frame `t` of the current run is complete on disk.
pub fn frame_done(t: u32) {
    if let Some(f) = &mut status().frames {
        f.3 = t + 1;
    }
}

/// Record something complete on disk that an interrupt message should mention.
pub fn note_complete(what: String) {
    status().complete.push(what);
}

/// The one line printed when a run was interrupted: what was running and what is complete
/// on disk, e.g. `interrupted: play of s.ron (variant `default`); frames 0–11 of 0..48
/// written to out/s/frames`.
pub fn message() -> String {
    let s = status();
    let what = match (&s.outer, &s.task) {
        (Some(o), Some(t)) => format!("{o}, during the {t}"),
        (Some(o), None) => o.clone(),
        (None, Some(t)) => t.clone(),
        (None, None) => "the run".into(),
    };
    let mut parts = s.complete.clone();
    match &s.frames {
        Some((dir, verb, a, next, end)) if next > a => {
            parts.push(format!("frames {a}–{} of {a}..{end} {verb} {}", next - 1, dir.display()))
        }
        Some((dir, _, a, _, end)) => parts.push(format!("no frame of {a}..{end} complete in {}", dir.display())),
        None => {}
    }
    if parts.is_empty() {
        parts.push("nothing complete on disk".into());
    }
    format!("interrupted: {what}; {}", parts.join("; "))
}

/// Record folders this process created (each after its parent).
pub fn note_created(dirs: impl IntoIterator<Item = PathBuf>) {
    status().created.extend(dirs);
}

/// Remove every folder this process created that is empty now, deepest first (a folder
/// emptied by removing its empty children goes too). Returns the folders removed.
pub fn remove_empty_folders() -> Vec<PathBuf> {
    let created = std::mem::take(&mut status().created);
    let mut removed = Vec::new();
    for d in created.iter().rev() {
        // `remove_dir` removes only an empty folder.
        if std::fs::remove_dir(d).is_ok() {
            removed.push(d.clone());
        }
    }
    removed
}

/// Track a temporary file while it is written (`on`) or after it was renamed or removed.
pub fn track_temp(path: &Path, on: bool) {
    let mut s = status();
    if on {
        s.temps.insert(path.to_path_buf());
    } else {
        s.temps.remove(path);
    }
}

/// Remove the temporary files still being written (for an exit that cannot wait for the
/// writers to finish).
pub fn remove_temp_files() {
    let temps = std::mem::take(&mut status().temps);
    for t in temps {
        let _ = std::fs::remove_file(t);
    }
}
