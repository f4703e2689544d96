//! Atomic file writes: the one way the core (and, through
//! `quadrig.write_atomic`, the Python CLI) writes an output file.
//!
//! Each file is written to a temporary file in the same folder
//! (`.NAME.PID.N.tmp`, created exclusively), flushed with `fsync`, then
//! renamed over the target, and the folder is synced so the rename itself
//! survives a crash. A reader therefore sees the old file or the new one,
//! never a mix: writing `rig.glb` on a full disk (or past `RLIMIT_FSIZE`)
//! leaves the earlier `rig.glb` byte for byte, where `std::fs::write`
//! truncated it in place. On any failure the temporary files are removed
//! and the error names the target path.
//!
//! [`write_atomic_all`] stages several files before renaming any (a
//! `.gltf` and its `.bin`), so a failure while writing leaves all the old
//! files; only a failing rename (rare: the data is already on disk) can
//! leave some replaced and some not.

use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Distinguishes temporary files of concurrent writes in one process.
static COUNTER: AtomicU64 = AtomicU64::new(0);

/// Write `bytes` to `path` atomically (see the module docs).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic_all(&[(path, bytes)])
}

/// Write every `(path, bytes)` atomically: all are staged (written and
/// synced) before the first is renamed into place.
pub fn write_atomic_all(files: &[(&Path, &[u8])]) -> Result<()> {
    let mut staged: Vec<Staged> = Vec::with_capacity(files.len());
    for (path, bytes) in files {
        staged.push(Staged::write(path, bytes)?);
    }
    for s in staged.iter_mut() {
        s.commit()?;
    }
    Ok(())
}

/// A temporary file written beside its target; removed on drop unless
/// renamed.
struct Staged {
    target: PathBuf,
    temp: PathBuf,
    done: bool,
}

impl Staged {
    fn write(target: &Path, bytes: &[u8]) -> Result<Staged> {
        let io = |source| Error::Io {
            path: target.to_path_buf(),
            source,
        };
        let name = target
            .file_name()
            .ok_or_else(|| Error::invalid(format!("{}: not a file path", target.display())))?;
        if target.is_dir() {
            return Err(io(std::io::Error::other(
                "is a directory, cannot write a file there",
            )));
        }
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let mut temp_name = std::ffi::OsString::from(".");
        temp_name.push(name);
        temp_name.push(format!(".{}.{n}.tmp", std::process::id()));
        let temp = target.with_file_name(temp_name);
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&temp)
            .map_err(io)?;
        // From here on `Drop` removes the temporary file on failure.
        let staged = Staged {
            target: target.to_path_buf(),
            temp,
            done: false,
        };
        let mut file = file;
        file.write_all(bytes).map_err(io)?;
        file.sync_all().map_err(io)?;
        Ok(staged)
    }

    fn commit(&mut self) -> Result<()> {
        std::fs::rename(&self.temp, &self.target).map_err(|source| Error::Io {
            path: self.target.clone(),
            source,
        })?;
        self.done = true;
        // Make the rename durable; a folder that cannot be opened or synced
        // (some file systems) does not undo a write that has happened.
        if let Some(dir) = self.target.parent() {
            let dir = if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            };
            if let Ok(d) = std::fs::File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("quadrig-atomic-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn entries(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn replaces_whole_file_and_leaves_no_temp() {
        let d = temp_dir("ok");
        let p = d.join("out.json");
        write_atomic(&p, b"first version, longer").unwrap();
        write_atomic(&p, b"second").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second");
        assert_eq!(entries(&d), ["out.json"]);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn failed_rename_keeps_old_files_and_removes_temps() {
        let d = temp_dir("fail");
        let good = d.join("a.bin");
        std::fs::write(&good, b"old a").unwrap();
        // A non-empty folder in the way of the second file: staging of the
        // first succeeds, the second is refused before anything is renamed.
        let blocked = d.join("b.gltf");
        std::fs::create_dir(&blocked).unwrap();
        std::fs::write(blocked.join("keep"), b"x").unwrap();
        let e = write_atomic_all(&[(&good, b"new a"), (&blocked, b"new b")]).unwrap_err();
        assert!(e.to_string().contains("b.gltf"), "{e}");
        assert_eq!(std::fs::read(&good).unwrap(), b"old a");
        assert_eq!(entries(&d), ["a.bin", "b.gltf"]);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn missing_folder_error_names_the_path() {
        let p = Path::new("/nonexistent-quadrig-dir/rig.glb");
        let e = write_atomic(p, b"x").unwrap_err();
        assert!(
            matches!(e, Error::Io { .. }) && e.to_string().contains("rig.glb"),
            "{e}"
        );
    }
}
