//! Reading a file the user names: the one check of what the path is before it is opened, and
//! the one size limit (docs/outputs.md, "Inputs"). Opening a named pipe (FIFO) blocks until
//! something writes to it, and a device such as `/dev/zero` never ends, so neither is
//! opened: the path's metadata is read first (which never blocks), and only a regular file,
//! or an anonymous pipe where a command reads a stream on purpose, is read, at most
//! [`MAX_INPUT_BYTES`] of it.

use crate::error::InputError;
use std::io::Read;
use std::path::Path;

/// The largest input file read into memory, bytes (1 GiB): far above any cohort, meal log,
/// CGM record or scenario, far below this machine's memory.
pub(crate) const MAX_INPUT_BYTES: u64 = 1 << 30;

/// What a command accepts besides a regular file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Accept {
    /// Regular files only (scenarios, cohorts, settings, run directories' files).
    RegularFile,
    /// Also an anonymous pipe given as `/dev/fd/N` (a shell's `<(zcat x.gz)`), read to its
    /// end: `trial metrics` reads a CGM record so. A *named* pipe is still refused, since
    /// opening it waits for a writer that may never come.
    FileOrStream,
}

/// Why `path` is not an input a command can read (`does not exist`, `is a directory, not a
/// file`, `is a named pipe (FIFO), not a regular file`, ...), or `None` when it is.
pub(crate) fn why_not_readable(path: &Path, accept: Accept) -> Option<String> {
    use std::os::unix::fs::FileTypeExt;
    let meta = match std::fs::metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Some(match std::fs::symlink_metadata(path) {
                Ok(_) => "is a symbolic link to a file that does not exist".into(),
                Err(_) => "does not exist".into(),
            });
        }
        Err(e) => return Some(format!("cannot be read: {e}")),
    };
    let kind = meta.file_type();
    if kind.is_file() {
        return None;
    }
    if kind.is_dir() {
        return Some("is a directory, not a file".into());
    }
    if kind.is_fifo() {
        return match (is_anonymous_pipe(path), accept) {
            (true, Accept::FileOrStream) => None,
            (true, Accept::RegularFile) => Some(
                "is a pipe, not a regular file (of the inputs, only `trial metrics`' CGM record \
                 may be a stream)"
                    .into(),
            ),
            (false, _) => Some("is a named pipe (FIFO), not a regular file".into()),
        };
    }
    if kind.is_char_device() || kind.is_block_device() {
        return Some("is a device, not a regular file".into());
    }
    if kind.is_socket() {
        return Some("is a socket, not a regular file".into());
    }
    Some("is not a regular file".into())
}

/// Why `path` cannot be read as a regular input file, or `None` when it can: one wording
/// for every input a file names.
pub(crate) fn not_a_file(path: &Path) -> Option<String> {
    why_not_readable(path, Accept::RegularFile)
}

/// A pipe that a shell's process substitution or redirection hands over (`/dev/fd/N`,
/// `/proc/self/fd/N`, `/dev/stdin`): a descriptor whose link names `pipe:[...]`, not a FIFO
/// on the file system (`5<>fifo` gives a descriptor that links to the FIFO's path, and is
/// refused as one).
fn is_anonymous_pipe(path: &Path) -> bool {
    let mut at = path.to_path_buf();
    for _ in 0..8 {
        match std::fs::read_link(&at) {
            Ok(target) if target.to_string_lossy().starts_with("pipe:[") => return true,
            Ok(target) => {
                at = match at.parent() {
                    Some(dir) if target.is_relative() => dir.join(target),
                    _ => target,
                }
            }
            Err(_) => return false,
        }
    }
    false
}

/// The bytes of an input file, refused (on `field`) unless [`why_not_readable`] accepts it
/// and it is at most [`MAX_INPUT_BYTES`] long.
pub fn read(path: &Path, field: &str, accept: Accept) -> Result<Vec<u8>, InputError> {
    if let Some(why) = why_not_readable(path, accept) {
        return Err(InputError::new(path, field, why));
    }
    let too_large = || {
        InputError::new(
            path,
            field,
            format!(
                "is larger than {} MiB, the most an input file may be",
                MAX_INPUT_BYTES >> 20
            ),
        )
    };
    // A regular file's size is known before reading it; a stream's only at its end.
    if std::fs::metadata(path).is_ok_and(|m| m.is_file() && m.len() > MAX_INPUT_BYTES) {
        return Err(too_large());
    }
    let file = std::fs::File::open(path)
        .map_err(|e| InputError::new(path, field, format!("cannot be read: {e}")))?;
    let mut bytes = Vec::new();
    file.take(MAX_INPUT_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| InputError::new(path, field, format!("cannot be read: {e}")))?;
    if bytes.len() as u64 > MAX_INPUT_BYTES {
        return Err(too_large());
    }
    Ok(bytes)
}

/// An input file as UTF-8 text (see [`read`]).
pub fn read_to_string(path: &Path, field: &str) -> Result<String, InputError> {
    let bytes = read(path, field, Accept::RegularFile)?;
    String::from_utf8(bytes)
        .map_err(|e| InputError::new(path, field, format!("is not UTF-8 text: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn special_files_are_named_for_what_they_are_and_never_opened() {
        let tmp = tempfile::tempdir().unwrap();
        let fifo = tmp.path().join("fifo");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        assert!(made.is_ok_and(|s| s.success()), "mkfifo");
        let link = tmp.path().join("dangling");
        std::os::unix::fs::symlink(tmp.path().join("nothing"), &link).unwrap();
        let file = tmp.path().join("f.txt");
        std::fs::write(&file, "x").unwrap();
        for (path, accept, want) in [
            (
                fifo.as_path(),
                Accept::RegularFile,
                Some("is a named pipe (FIFO)"),
            ),
            (
                fifo.as_path(),
                Accept::FileOrStream,
                Some("is a named pipe (FIFO)"),
            ),
            (
                Path::new("/dev/zero"),
                Accept::FileOrStream,
                Some("is a device"),
            ),
            (
                Path::new("/dev/null"),
                Accept::RegularFile,
                Some("is a device"),
            ),
            (tmp.path(), Accept::RegularFile, Some("is a directory")),
            (
                link.as_path(),
                Accept::RegularFile,
                Some("symbolic link to a file that does not"),
            ),
            (
                &tmp.path().join("none"),
                Accept::RegularFile,
                Some("does not exist"),
            ),
            (file.as_path(), Accept::RegularFile, None),
        ] {
            let got = why_not_readable(path, accept);
            match want {
                Some(w) => assert!(
                    got.as_deref().is_some_and(|g| g.contains(w)),
                    "{path:?}: {got:?}"
                ),
                None => assert_eq!(got, None),
            }
        }
        // A read of the FIFO returns at once with the refusal instead of waiting for a writer.
        let e = read(&fifo, "(file)", Accept::FileOrStream).unwrap_err();
        assert!(e.to_string().contains("named pipe"), "{e}");
    }

    #[test]
    fn a_pipe_handed_over_as_a_descriptor_is_a_stream_and_a_fifo_opened_so_is_not() {
        use std::os::fd::AsRawFd;
        let (reader, _writer) = std::io::pipe().unwrap();
        let fd = reader.as_raw_fd();
        for path in [format!("/dev/fd/{fd}"), format!("/proc/self/fd/{fd}")] {
            assert!(is_anonymous_pipe(Path::new(&path)), "{path}");
            assert_eq!(
                why_not_readable(Path::new(&path), Accept::FileOrStream),
                None
            );
        }
        let tmp = tempfile::tempdir().unwrap();
        let fifo = tmp.path().join("fifo");
        let made = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap();
        assert!(made.success());
        // Opened read-write, a FIFO never blocks the open; its descriptor names the FIFO.
        let held = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&fifo)
            .unwrap();
        let path = format!("/proc/self/fd/{}", held.as_raw_fd());
        assert!(!is_anonymous_pipe(Path::new(&path)));
        assert!(why_not_readable(Path::new(&path), Accept::FileOrStream).is_some());
        assert!(!is_anonymous_pipe(Path::new("/tmp/fd/63")));
    }
}
