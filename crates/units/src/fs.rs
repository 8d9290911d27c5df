//! Atomic file output shared by every saltus crate that writes files (checkpoints, beds,
//! summaries, CSV, plots, VTK).
//!
//! A target `DIR/NAME` is produced under a temporary `DIR/.tmp.PID-N.NAME` (same directory,
//! so the rename cannot cross file systems; the extension is kept, so writers that pick a
//! format from it still work; PID and a per-process counter N make it unique, so two writers
//! of the same target never share a temporary), flushed to disk (`fsync`), renamed over the
//! target and the directory entry synced. A reader therefore sees either an old complete file
//! or a new complete one, never a truncated file, even after `kill -9` or a power cut, and
//! with concurrent writers the last rename wins whole. A temporary left by a killed writer is
//! removed by [`remove_stale_temporaries`].

use std::io::Write;
use std::path::{Path, PathBuf};

/// Prefix of the temporary names ([`temporary_path`]).
pub const TEMP_PREFIX: &str = ".tmp.";

/// A failed write: which file, and what went wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WriteError {
    /// The file that could not be written (the target or its temporary).
    pub path: PathBuf,
    /// What went wrong (the operating system's message or the writer's error).
    pub reason: String,
}

impl std::fmt::Display for WriteError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.reason)
    }
}

impl std::error::Error for WriteError {}

fn context(path: &Path, e: impl std::fmt::Display) -> WriteError {
    WriteError {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

/// A fresh temporary file name under which `path` is written: `.tmp.PID-N.NAME` beside it
/// (unique per call within a process, and across processes by the PID).
pub fn temporary_path(path: &Path) -> Result<PathBuf, WriteError> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .ok_or_else(|| context(path, "not a file path"))?;
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    Ok(parent(path).join(format!(
        "{TEMP_PREFIX}{}-{n}.{}",
        std::process::id(),
        name.to_string_lossy()
    )))
}

fn parent(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// Writes `bytes` to `path` atomically and durably (see the module documentation).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    replace_with(path, |tmp| -> std::io::Result<()> {
        let mut f = std::fs::File::create(tmp)?;
        f.write_all(bytes)
    })
}

/// Produces `path` atomically with a writer that needs a file name (e.g. an image encoder):
/// `write(tmp)` creates the complete file at `tmp` (same directory and extension as
/// `path`); it is then synced and renamed over `path`. On error the temporary is removed
/// and `path` is left as it was.
pub fn replace_with<E: std::fmt::Display>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), WriteError> {
    let tmp = temporary_path(path)?;
    if let Err(e) = write(&tmp) {
        let _ = std::fs::remove_file(&tmp);
        return Err(context(path, e));
    }
    let synced = std::fs::OpenOptions::new()
        .write(true)
        .open(&tmp)
        .and_then(|f| f.sync_all());
    if let Err(e) = synced {
        let _ = std::fs::remove_file(&tmp);
        return Err(context(&tmp, e));
    }
    if let Err(e) = std::fs::rename(&tmp, path) {
        let _ = std::fs::remove_file(&tmp);
        return Err(context(path, e));
    }
    sync_dir(parent(path));
    Ok(())
}

/// Syncs a directory entry (after a rename or removal). Best effort: not every platform
/// can open a directory for syncing.
pub fn sync_dir(dir: &Path) {
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
}

/// Removes temporaries left in `dir` by killed writers: this module's `.tmp.*` files
/// and the `.NAME.tmp-PID` files of saltus 0.1 and earlier. Returns how many were removed.
/// Call it only when no other process writes into `dir`.
pub fn remove_stale_temporaries(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let old_style = name.starts_with('.')
            && name
                .rsplit_once(".tmp-")
                .is_some_and(|(_, pid)| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()));
        if (name.starts_with(TEMP_PREFIX) || old_style)
            && e.file_type().is_ok_and(|t| t.is_file())
            && std::fs::remove_file(e.path()).is_ok()
        {
            removed += 1;
        }
    }
    if removed > 0 {
        sync_dir(dir);
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("saltus-fs-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn writes_replace_and_leave_no_temporary() {
        let d = scratch("replace");
        let p = d.join("a.json");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        let names: Vec<_> = std::fs::read_dir(&d).unwrap().flatten().collect();
        assert_eq!(names.len(), 1, "{names:?}");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_failed_writer_keeps_the_old_file() {
        let d = scratch("fail");
        let p = d.join("plot.png");
        write_atomic(&p, b"old").unwrap();
        let err = replace_with(&p, |tmp| -> Result<(), &str> {
            assert_eq!(tmp.extension().unwrap(), "png");
            std::fs::write(tmp, b"half").unwrap();
            Err("encoder failed")
        })
        .unwrap_err();
        assert!(err.to_string().contains("plot.png") && err.to_string().contains("encoder"));
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        let names: Vec<_> = std::fs::read_dir(&d).unwrap().flatten().collect();
        assert_eq!(names.len(), 1, "the temporary is removed: {names:?}");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn concurrent_writers_of_one_target_never_leave_a_mixed_file() {
        let d = scratch("concurrent");
        let p = d.join("manifest.json");
        let a = vec![b'a'; 1 << 16];
        let b = vec![b'b'; 1 << 16];
        std::thread::scope(|s| {
            for bytes in [&a, &b] {
                let p = &p;
                s.spawn(move || {
                    for _ in 0..50 {
                        write_atomic(p, bytes).unwrap();
                    }
                });
            }
        });
        let got = std::fs::read(&p).unwrap();
        assert!(
            got == a || got == b,
            "a mixed or truncated file of {} bytes",
            got.len()
        );
        let names: Vec<_> = std::fs::read_dir(&d).unwrap().flatten().collect();
        assert_eq!(names.len(), 1, "{names:?}");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn stale_temporaries_are_removed() {
        let d = scratch("stale");
        std::fs::write(d.join(".tmp.4321-0.summary.json"), b"x").unwrap();
        std::fs::write(d.join(".summary.json.tmp-1234"), b"x").unwrap();
        std::fs::write(d.join("summary.json"), b"keep").unwrap();
        std::fs::write(d.join(".hidden"), b"keep").unwrap();
        assert_eq!(remove_stale_temporaries(&d), 2);
        assert!(d.join("summary.json").exists() && d.join(".hidden").exists());
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn unwritable_targets_give_errors_naming_the_file() {
        let e = write_atomic(Path::new("/nonexistent-dir/x.csv"), b"x").unwrap_err();
        assert!(e.to_string().contains("x.csv"), "{e}");
    }
}
