//! One writer per output directory. A run, merge or calibration holds `OUT/.trial.lock`
//! (its process id) while it works; a second one into the same directory is refused at once,
//! naming the holder, instead of computing everything and silently replacing the first's
//! tables. A lock left by a process that no longer exists (a killed run) is taken over, so
//! `--resume` after `kill -9` just works; a file that names no process is never taken over.
//! The lock is released when the holder is dropped.

use crate::error::InputError;
use std::path::{Path, PathBuf};

pub(crate) const LOCK_FILE: &str = ".trial.lock";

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
    /// What this acquisition wrote into the lock file.
    text: String,
}

/// Checks that `out` is, or can become, a directory: it and its first existing ancestor must
/// be directories (a path through a file is bad usage, not an I/O failure).
pub(crate) fn check_out_dir(flag: &str, out: &Path) -> Result<(), InputError> {
    if !out.exists() && out.symlink_metadata().is_ok() {
        return Err(InputError::arg(
            flag,
            format!(
                "{} is a symbolic link to nothing: remove it, or make the directory it names",
                out.display()
            ),
        ));
    }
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

/// What a lock file holds: the holder's process id and a token unique to this acquisition
/// (so a holder recognises its own file, and a stale lock is told apart from a fresh one).
fn lock_text(token: &str) -> String {
    format!("{} {token}\n", std::process::id())
}

/// The process id a lock file names (`None` for a file trial did not write).
fn holder_pid(text: &str) -> Option<u32> {
    text.split_whitespace().next()?.parse().ok()
}

/// A token no other acquisition has: this process's id, a per-process counter and the clock.
fn unique_token() -> String {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    format!("{}-{n}-{nanos}", std::process::id())
}

impl OutLock {
    /// Takes the lock of `out` (creating the directory).
    ///
    /// The lock file appears with its content in one step: the text is written to a file of
    /// this acquisition's own, which is then hard-linked to `.trial.lock`; the link fails if
    /// the lock exists, so of any number of simultaneous takers exactly one succeeds, and no
    /// one ever sees an empty or half-written lock. A lock whose process is gone is stale: it
    /// is renamed away (only one taker can), checked to be the stale file it was read as (a
    /// fresh lock grabbed by mistake is put back), and removed. See docs/outputs.md.
    pub fn acquire(out: &Path) -> Result<OutLock, LockError> {
        std::fs::create_dir_all(out).map_err(LockError::Io)?;
        let path = out.join(LOCK_FILE);
        let token = unique_token();
        let text = lock_text(&token);
        let mine = out.join(format!("{LOCK_FILE}.{token}"));
        std::fs::write(&mine, &text).map_err(LockError::Io)?;
        let result = Self::link(out, &path, &mine, &token);
        let _ = std::fs::remove_file(&mine);
        result.map(|()| OutLock { path, text })
    }

    fn link(out: &Path, path: &Path, mine: &Path, token: &str) -> Result<(), LockError> {
        for _attempt in 0..100 {
            match std::fs::hard_link(mine, path) {
                Ok(()) => return Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(e) => return Err(LockError::Io(e)),
            }
            let Ok(seen) = std::fs::read_to_string(path) else {
                continue; // released in between: try again
            };
            match holder_pid(&seen) {
                Some(pid) if !alive(pid) => {
                    // Stale. Move it aside under a name of our own, then make sure what we
                    // moved is the file we judged stale.
                    let aside = out.join(format!("{LOCK_FILE}.stale-{token}"));
                    if std::fs::rename(path, &aside).is_err() {
                        continue; // someone else moved it first
                    }
                    let moved = std::fs::read_to_string(&aside).unwrap_or_default();
                    if moved != seen {
                        // A fresh lock taken in between: give it back.
                        let _ = std::fs::hard_link(&aside, path);
                    }
                    let _ = std::fs::remove_file(&aside);
                }
                Some(pid) => {
                    return Err(LockError::Held(InputError::new(
                        out,
                        "--out",
                        format!(
                            "is in use by another trial process (pid {pid}, {}); wait for it, \
                             or use another --out",
                            path.display()
                        ),
                    )));
                }
                None => {
                    return Err(LockError::Held(InputError::new(
                        out,
                        "--out",
                        format!(
                            "{} exists but does not name a trial process; if no trial command \
                             is writing here, remove it",
                            path.display()
                        ),
                    )));
                }
            }
        }
        Err(LockError::Io(std::io::Error::other(format!(
            "could not take {} (other processes keep taking it)",
            path.display()
        ))))
    }
}

impl Drop for OutLock {
    fn drop(&mut self) {
        // Remove the lock only while it is still this acquisition's own file.
        if std::fs::read_to_string(&self.path).is_ok_and(|t| t == self.text) {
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
        // A lock of a process that does not exist (above Linux's largest pid, 2^22).
        std::fs::write(out.join(LOCK_FILE), "4194304000 old-token\n").unwrap();
        let again = OutLock::acquire(&out).unwrap();
        drop(again);
        // Nothing of ours is left beside the lock: no temporaries, no stale copies.
        let left: Vec<_> = std::fs::read_dir(&out).unwrap().collect();
        assert!(left.is_empty(), "{left:?}");
    }

    #[test]
    fn a_file_that_names_no_process_is_not_taken_over() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join(LOCK_FILE), "").unwrap();
        match OutLock::acquire(dir.path()) {
            Err(LockError::Held(e)) => assert!(e.message.contains("does not name"), "{e}"),
            other => panic!("{other:?}"),
        }
        assert!(dir.path().join(LOCK_FILE).exists());
    }

    #[test]
    fn a_dropped_lock_does_not_remove_a_lock_it_no_longer_owns() {
        let dir = tempfile::tempdir().unwrap();
        let lock = OutLock::acquire(dir.path()).unwrap();
        std::fs::write(dir.path().join(LOCK_FILE), "1 someone-else\n").unwrap();
        drop(lock);
        assert!(dir.path().join(LOCK_FILE).exists());
    }

    /// Two takers released at the same instant, 200 times over, on an empty directory and on
    /// one holding a stale lock: exactly one of each pair wins.
    #[test]
    fn of_two_simultaneous_takers_exactly_one_wins() {
        let dir = tempfile::tempdir().unwrap();
        for round in 0..200 {
            for stale in [false, true] {
                let out = dir.path().join(format!("r{round}-{stale}"));
                std::fs::create_dir_all(&out).unwrap();
                if stale {
                    std::fs::write(out.join(LOCK_FILE), "4194304000 dead\n").unwrap();
                }
                let gate = std::sync::Barrier::new(2);
                let won: Vec<Option<OutLock>> = std::thread::scope(|s| {
                    let takers: Vec<_> = (0..2)
                        .map(|_| {
                            s.spawn(|| {
                                gate.wait();
                                match OutLock::acquire(&out) {
                                    Ok(l) => Some(l),
                                    Err(LockError::Held(_)) => None,
                                    Err(e) => panic!("{e:?}"),
                                }
                            })
                        })
                        .collect();
                    takers.into_iter().map(|t| t.join().unwrap()).collect()
                });
                let winners = won.iter().filter(|w| w.is_some()).count();
                assert_eq!(winners, 1, "round {round}, stale lock {stale}");
                drop(won);
                assert!(
                    !out.join(LOCK_FILE).exists(),
                    "round {round}: lock left behind"
                );
            }
        }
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
