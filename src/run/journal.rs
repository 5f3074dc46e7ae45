//! Who owns an output directory's journal. `trial run` and `trial calibrate` journal their
//! results as part files under `OUT/parts/`; `OUT/parts/journal.json` names the command and
//! the scenario or protocol that wrote them. A command continues, discards or removes only a
//! journal that names it; a journal of another command or another scenario or protocol is
//! refused with a message saying how to continue it, and files no journal claims (a user's
//! own `parts/`) are never touched. Removing a journal removes only the files trial writes
//! there (part files, their temporaries, `journal.json`) and then the directories left empty.
//! See docs/outputs.md.

use crate::error::InputError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The file that names a journal's owner.
pub(crate) const OWNER_FILE: &str = "journal.json";

/// What wrote a journal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Owner {
    /// `run` or `calibrate`.
    pub command: String,
    /// The scenario's or protocol's name.
    pub name: String,
    /// The scenario or protocol file as given on the command line.
    pub source: String,
    /// The fingerprint of the inputs (run) or the protocol file's SHA-256 (calibrate); each
    /// part is checked against its own fingerprint when read back.
    pub sha256: String,
    pub trial_version: String,
    /// The build that opened the journal ([`crate::build::describe`]); each part records its
    /// own build, which is what resume and merge check.
    #[serde(default)]
    pub build: String,
}

impl Owner {
    pub fn new(command: &str, name: &str, source: &Path, sha256: &str) -> Owner {
        Owner {
            command: command.into(),
            name: name.into(),
            source: source.display().to_string(),
            sha256: sha256.into(),
            trial_version: env!("CARGO_PKG_VERSION").into(),
            build: crate::build::describe(),
        }
    }

    /// The same command for the same scenario or protocol (its inputs may have changed).
    fn same_work(&self, other: &Owner) -> bool {
        self.command == other.command && self.name == other.name
    }

    fn describe(&self) -> String {
        let what = if self.command == "calibrate" {
            "protocol"
        } else {
            "scenario"
        };
        format!("`trial {}` of {what} `{}`", self.command, self.name)
    }
}

/// What the command line asked for the journal it finds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Start afresh; a journal with results in it is an error.
    Fresh,
    /// Keep the results of an interrupted run of the same work.
    Resume,
    /// Discard the results of an earlier run of the same work.
    Restart,
}

impl Mode {
    /// The mode of `--resume` / `--restart` (which clap makes exclusive).
    pub fn from_flags(resume: bool, restart: bool) -> Mode {
        match (resume, restart) {
            (_, true) => Mode::Restart,
            (true, false) => Mode::Resume,
            (false, false) => Mode::Fresh,
        }
    }
}

/// Makes `dir` the journal of `owner`, as `mode` says; `out` is the command's `--out` (for
/// the messages). After it returns, `dir` exists and names `owner`.
pub fn open(dir: &Path, out: &Path, owner: &Owner, mode: Mode) -> Result<(), InputError> {
    let owner_path = dir.join(OWNER_FILE);
    let found: Option<Owner> = match std::fs::read(&owner_path) {
        Ok(bytes) => Some(serde_json::from_slice(&bytes).map_err(|e| {
            InputError::new(
                &owner_path,
                "(file)",
                format!(
                    "is not a trial journal ({e}); trial leaves {} alone",
                    dir.display()
                ),
            )
        })?),
        Err(_) => None,
    };
    match found {
        Some(theirs) if !theirs.same_work(owner) => {
            let cmd = if theirs.command == "calibrate" {
                "calibrate"
            } else {
                "run"
            };
            return Err(InputError::new(
                dir,
                "(directory)",
                format!(
                    "holds the journal of an unfinished {} ({}), not of this {}; continue it \
                     with `trial {cmd} {} --out {} --resume`, or use another --out",
                    theirs.describe(),
                    theirs.source,
                    owner.describe(),
                    theirs.source,
                    out.display()
                ),
            ));
        }
        Some(_) => {
            let results = parts_under(dir).len();
            match mode {
                Mode::Restart => remove(dir).map_err(|e| io_error(dir, e))?,
                Mode::Fresh if results > 0 => {
                    return Err(InputError::new(
                        dir,
                        "(directory)",
                        format!(
                            "holds {results} results of an unfinished {}; pass --resume to \
                             keep them or --restart to discard them",
                            owner.describe()
                        ),
                    ));
                }
                _ => {}
            }
        }
        None => {
            // A command killed while it wrote journal.json leaves only its temporary: that is
            // trial's own, and the journal was never started.
            let entries: Vec<PathBuf> = std::fs::read_dir(dir)
                .map(|d| d.filter_map(|e| e.ok()).map(|e| e.path()).collect())
                .unwrap_or_default();
            if !entries.is_empty() && entries.iter().all(|p| is_temporary(p)) {
                for p in &entries {
                    std::fs::remove_file(p).map_err(|e| io_error(p, e))?;
                }
            } else if !entries.is_empty() {
                return Err(InputError::new(
                    dir,
                    "(directory)",
                    format!(
                        "holds files that no trial journal claims (no {OWNER_FILE}); trial \
                         journals its results there and will not touch them: move them, or \
                         use another --out"
                    ),
                ));
            }
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| io_error(dir, e))?;
    let json = serde_json::to_vec_pretty(owner).expect("an owner always encodes");
    crate::atomic::write(&owner_path, &json).map_err(|e| io_error(&owner_path, e))
}

fn io_error(path: &Path, e: std::io::Error) -> InputError {
    InputError::new(path, "(directory)", format!("cannot be written: {e}"))
}

/// Is this a file trial writes into a journal?
fn is_ours(path: &Path) -> bool {
    let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return false;
    };
    let part =
        !name.starts_with('.') && name.ends_with(&format!(".{}", crate::run::parts::EXTENSION));
    part || is_temporary(path) || name == OWNER_FILE
}

/// A hidden temporary of trial's writers (`.<name>.tmp-<pid>[-<n>]`), never a final file.
fn is_temporary(path: &Path) -> bool {
    path.is_file()
        && path
            .file_name()
            .map(|n| n.to_string_lossy())
            .is_some_and(|n| n.starts_with('.') && n.contains(".tmp-"))
}

/// Every part file under `dir`, at any depth (a calibration keeps one directory per setting).
fn parts_under(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for path in entries.filter_map(|e| e.ok()).map(|e| e.path()) {
            if path.is_dir() {
                stack.push(path);
            } else if is_ours(&path) && path.file_name().is_some_and(|n| n != OWNER_FILE) {
                found.push(path);
            }
        }
    }
    found
}

/// Removes what trial wrote under `dir` (part files, temporaries, the owner file), then every
/// directory left empty, `dir` included. Anything else stays, with the directories holding it.
pub fn remove(dir: &Path) -> std::io::Result<()> {
    if !dir.is_dir() {
        return Ok(());
    }
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        if path.is_dir() && !path.is_symlink() {
            remove(&path)?;
        } else if is_ours(&path) {
            std::fs::remove_file(&path)?;
        }
    }
    if std::fs::read_dir(dir)?.next().is_none() {
        std::fs::remove_dir(dir)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn owner(command: &str, name: &str) -> Owner {
        Owner::new(command, name, Path::new("x.toml"), "abc")
    }

    #[test]
    fn a_journal_of_other_work_is_refused_in_every_mode_and_kept() {
        let dir = tempfile::tempdir().unwrap();
        let j = dir.path().join("parts");
        open(
            &j,
            dir.path(),
            &owner("calibrate", "protocol_a"),
            Mode::Fresh,
        )
        .unwrap();
        std::fs::write(j.join("a0-p1-00.part"), "x").unwrap();
        for mode in [Mode::Fresh, Mode::Resume, Mode::Restart] {
            for other in [owner("calibrate", "protocol_b"), owner("run", "protocol_a")] {
                let e = open(&j, dir.path(), &other, mode).unwrap_err();
                assert!(e.message.contains("protocol `protocol_a`"), "{e}");
                assert!(e.message.contains("trial calibrate x.toml"), "{e}");
            }
        }
        assert!(j.join("a0-p1-00.part").exists());
    }

    #[test]
    fn files_no_journal_claims_are_refused_and_never_removed() {
        let dir = tempfile::tempdir().unwrap();
        let j = dir.path().join("parts");
        std::fs::create_dir_all(&j).unwrap();
        std::fs::write(j.join("my_notes.txt"), "mine").unwrap();
        for mode in [Mode::Fresh, Mode::Resume, Mode::Restart] {
            let e = open(&j, dir.path(), &owner("run", "s"), mode).unwrap_err();
            assert!(e.message.contains("no trial journal claims"), "{e}");
        }
        assert!(j.join("my_notes.txt").exists());
    }

    /// Regression (a flake of the lock test): a command killed while it wrote journal.json
    /// left only the owner file's temporary, and the next command refused the directory as
    /// holding foreign files.
    #[test]
    fn a_journal_killed_while_being_started_is_not_foreign() {
        let dir = tempfile::tempdir().unwrap();
        let j = dir.path().join("parts");
        std::fs::create_dir_all(&j).unwrap();
        std::fs::write(j.join(".journal.json.tmp-4194304000"), "{").unwrap();
        open(&j, dir.path(), &owner("run", "s"), Mode::Fresh).unwrap();
        let left: Vec<_> = std::fs::read_dir(&j)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(left, [OWNER_FILE]);
    }

    #[test]
    fn the_owner_resumes_restarts_or_is_told_to_choose() {
        let dir = tempfile::tempdir().unwrap();
        let j = dir.path().join("parts");
        let me = owner("run", "s");
        open(&j, dir.path(), &me, Mode::Fresh).unwrap();
        // An empty journal of the same work: a fresh start is fine.
        open(&j, dir.path(), &me, Mode::Fresh).unwrap();
        std::fs::write(j.join("a0-p1-00.part"), "x").unwrap();
        let e = open(&j, dir.path(), &me, Mode::Fresh).unwrap_err();
        assert!(e.message.contains("holds 1 results"), "{e}");
        open(&j, dir.path(), &me, Mode::Resume).unwrap();
        assert!(j.join("a0-p1-00.part").exists());
        open(&j, dir.path(), &me, Mode::Restart).unwrap();
        assert!(!j.join("a0-p1-00.part").exists());
        assert!(j.join(OWNER_FILE).exists());
    }

    #[test]
    fn removing_a_journal_keeps_what_trial_did_not_write() {
        let dir = tempfile::tempdir().unwrap();
        let j = dir.path().join("parts");
        open(&j, dir.path(), &owner("calibrate", "p"), Mode::Fresh).unwrap();
        let setting = j.join("s0-0123456789abcdef");
        std::fs::create_dir_all(&setting).unwrap();
        std::fs::write(setting.join("a0-p1-00.part"), "x").unwrap();
        std::fs::write(setting.join(".a0-p2-00.part.tmp-1-2"), "x").unwrap();
        std::fs::create_dir_all(j.join("empty")).unwrap();
        remove(&j).unwrap();
        assert!(!j.exists());

        open(&j, dir.path(), &owner("calibrate", "p"), Mode::Fresh).unwrap();
        std::fs::create_dir_all(&setting).unwrap();
        std::fs::write(setting.join("a0-p1-00.part"), "x").unwrap();
        std::fs::write(setting.join("keep.csv"), "mine").unwrap();
        remove(&j).unwrap();
        assert!(setting.join("keep.csv").exists());
        assert!(!setting.join("a0-p1-00.part").exists());
        assert!(!j.join(OWNER_FILE).exists());
    }
}
