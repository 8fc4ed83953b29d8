//! Atomic file output: every output is written to a temporary file beside its target and
//! renamed into place, so an interrupted run never leaves a half-written file.

use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// The temporary path `write_atomic` writes to before renaming: `dir/.name.<pid>.tmp`.
/// The process id keeps concurrent runs writing into one folder (shards of a job array)
/// out of each other's temporary files.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// True for a temporary file of [`write_atomic`] whose writing process no longer runs (an
/// interrupted run's leftover). Only judged where `/proc` tells which processes run.
pub fn is_stale_temp(file_name: &str) -> bool {
    let Some(stem) = file_name.strip_prefix('.').and_then(|n| n.strip_suffix(".tmp")) else { return false };
    let Some(pid) = stem.rsplit('.').next().and_then(|p| p.parse::<u32>().ok()) else { return false };
    Path::new("/proc/self").exists() && pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists()
}

/// Write `path` atomically: `write` fills the temporary file, which is then renamed to `path`.
/// On failure the temporary file is removed and `path` is left as it was. An interrupt
/// ([`crate::interrupt`]) is honoured between frames, not here, so a frame's files are
/// written together or not at all.
pub fn write_atomic(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let tmp = temp_path(path);
    crate::interrupt::track_temp(&tmp, true);
    let result = write(&tmp).and_then(|()| std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e)));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    crate::interrupt::track_temp(&tmp, false);
    result
}

/// Write bytes to `path` atomically.
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic(path, |tmp| std::fs::write(tmp, bytes).map_err(|e| Error::io(path, e)))
}

/// Create a directory and its parents, naming it in the error (and, when it or one of its
/// parents is a file, that file). The folders it creates are recorded
/// ([`crate::interrupt::note_created`]) so that those still empty at exit can be removed.
pub fn create_dir(path: &Path) -> Result<()> {
    let missing: Vec<PathBuf> = path.ancestors().take_while(|a| !a.as_os_str().is_empty() && !a.exists()).map(Path::to_path_buf).collect();
    if let Some(file) = path.ancestors().find(|a| !a.as_os_str().is_empty() && a.exists() && !a.is_dir()) {
        return Err(Error::NotAFolder { path: path.to_path_buf(), file: file.to_path_buf() });
    }
    std::fs::create_dir_all(path).map_err(|e| Error::io(path, e))?;
    crate::interrupt::note_created(missing.into_iter().rev());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_leaves_no_file() {
        let dir = std::env::temp_dir().join(format!("dibl-io-{}", std::process::id()));
        create_dir(&dir).unwrap();
        let target = dir.join("x.bin");
        let r = write_atomic(&target, |tmp| {
            std::fs::write(tmp, b"partial").unwrap();
            Err(Error::NonFinite { what: "test".into() })
        });
        assert!(r.is_err());
        assert!(!target.exists());
        assert!(!temp_path(&target).exists());
        write_bytes_atomic(&target, b"whole").unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"whole");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
