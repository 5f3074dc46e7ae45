//! One writer per output directory. A run, merge or calibration holds `OUT/.trial.lock`
//! (its process id) while it works; a second one into the same directory is refused at once,
//! naming the holder, instead of computing everything and silently replacing the first's
//! tables. A lock left by a process that no longer exists (a killed run) is taken over, so
//! `--resume` after `kill -9` just works. The lock is released when the holder is dropped.

use crate::error::InputError;
use std::io::Write;
use std::path::{Path, PathBuf};

pub const LOCK_FILE: &str = ".trial.lock";

/// Why the lock could not be taken.
#[derive(Debug)]
pub enum LockError {
    /// Another live process holds it.
    Held(InputError),
    /// The directory or the lock file could not be written.
    Io(std::io::Error),
}

/// A held lock; dropping it removes the lock file.
#[derive(Debug)]
pub struct OutLock {
    path: PathBuf,
}

/// Checks that `out` is, or can become, a directory: it and its first existing ancestor must
/// be directories (a path through a file is bad usage, not an I/O failure).
pub fn check_out_dir(flag: &str, out: &Path) -> Result<(), InputError> {
    if out.exists() && !out.is_dir() {
        return Err(InputError::arg(
            flag,
            format!("{} exists and is not a directory", out.display()),
        ));
    }
    let mut p = out.parent();
    while let Some(a) = p.filter(|a| !a.as_os_str().is_empty()) {
        if a.exists() {
            if !a.is_dir() {
                return Err(InputError::arg(
                    flag,
                    format!(
                        "{} is a file, so {} cannot be made",
                        a.display(),
                        out.display()
                    ),
                ));
            }
            break;
        }
        p = a.parent();
    }
    Ok(())
}

fn alive(pid: u32) -> bool {
    // Linux and the BSDs with procfs: /proc/<pid> exists while the process does. Elsewhere
    // a lock is taken as live (the safe side): remove a stale one by hand.
    let proc_root = Path::new("/proc/self");
    if !proc_root.exists() {
        return true;
    }
    Path::new(&format!("/proc/{pid}")).exists()
}

impl OutLock {
    /// Takes the lock of `out` (creating the directory).
    pub fn acquire(out: &Path) -> Result<OutLock, LockError> {
        std::fs::create_dir_all(out).map_err(LockError::Io)?;
        let path = out.join(LOCK_FILE);
        for _attempt in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    writeln!(f, "{}", std::process::id()).map_err(LockError::Io)?;
                    return Ok(OutLock { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let holder = std::fs::read_to_string(&path)
                        .ok()
                        .and_then(|t| t.trim().parse::<u32>().ok());
                    match holder {
                        Some(pid) if alive(pid) => {
                            return Err(LockError::Held(InputError::new(
                                out,
                                "--out",
                                format!(
                                    "is in use by another trial process (pid {pid}, {}); \
                                     wait for it, or use another --out",
                                    path.display()
                                ),
                            )));
                        }
                        // Stale (the holder is gone) or half-written: take it over.
                        _ => {
                            let _ = std::fs::remove_file(&path);
                        }
                    }
                }
                Err(e) => return Err(LockError::Io(e)),
            }
        }
        Err(LockError::Io(std::io::Error::other(format!(
            "could not take {} (another process keeps taking it)",
            path.display()
        ))))
    }
}

impl Drop for OutLock {
    fn drop(&mut self) {
        let ours = std::fs::read_to_string(&self.path)
            .ok()
            .and_then(|t| t.trim().parse::<u32>().ok())
            == Some(std::process::id());
        if ours {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_lock_refuses_a_second_holder_and_a_stale_one_is_taken_over() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        let lock = OutLock::acquire(&out).unwrap();
        match OutLock::acquire(&out) {
            Err(LockError::Held(e)) => {
                assert!(e.message.contains(&format!("pid {}", std::process::id())))
            }
            other => panic!("{other:?}"),
        }
        drop(lock);
        assert!(!out.join(LOCK_FILE).exists());
        // A lock of a process that does not exist (pid 0 is never a user process).
        std::fs::write(out.join(LOCK_FILE), "4194304000\n").unwrap();
        let again = OutLock::acquire(&out).unwrap();
        drop(again);
    }

    #[test]
    fn a_path_through_a_file_is_bad_usage() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("f.txt");
        std::fs::write(&file, "x").unwrap();
        assert!(check_out_dir("--out", &file.join("sub/out")).is_err());
        assert!(check_out_dir("--out", &file).is_err());
        assert!(check_out_dir("--out", &dir.path().join("new/out")).is_ok());
    }
}
