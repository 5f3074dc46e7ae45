//! Input errors: everything wrong with what the user gave us, located by file, line, column
//! and field. The CLI maps these to exit code 2 and writes nothing. [`Failure`] is how any
//! command ends badly: bad input (exit 2) or the machine (I/O, environment: exit 3).

use std::fmt;
use std::path::{Path, PathBuf};

/// How a command or a library run failed.
#[derive(Debug)]
pub enum Failure {
    /// Bad input or usage: exit 2, nothing written.
    Input(InputError),
    /// An I/O or environment failure (writing outputs, locking, starting threads): exit 3.
    Io(anyhow::Error),
}

impl From<InputError> for Failure {
    fn from(e: InputError) -> Self {
        Failure::Input(e)
    }
}

impl From<anyhow::Error> for Failure {
    fn from(e: anyhow::Error) -> Self {
        Failure::Io(e)
    }
}

impl From<std::io::Error> for Failure {
    fn from(e: std::io::Error) -> Self {
        Failure::Io(e.into())
    }
}

/// A problem in a user-supplied file or argument.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct InputError {
    /// The file at fault, or `None` for a command-line argument.
    pub file: Option<PathBuf>,
    /// 1-based line, when known.
    pub line: Option<usize>,
    /// 1-based column, when known.
    pub column: Option<usize>,
    /// The field (TOML key path, CSV column, MAT variable, CLI flag).
    pub field: String,
    pub message: String,
}

impl InputError {
    pub fn new(file: &Path, field: impl Into<String>, message: impl Into<String>) -> Self {
        InputError {
            file: Some(file.to_path_buf()),
            line: None,
            column: None,
            field: field.into(),
            message: message.into(),
        }
    }

    /// An error in a command-line argument.
    pub fn arg(flag: impl Into<String>, message: impl Into<String>) -> Self {
        InputError {
            file: None,
            line: None,
            column: None,
            field: flag.into(),
            message: message.into(),
        }
    }

    pub fn at_line(mut self, line: usize) -> Self {
        self.line = Some(line);
        self
    }

    pub fn at(mut self, line: usize, column: usize) -> Self {
        self.line = Some(line);
        self.column = Some(column);
        self
    }
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.file {
            Some(path) => write!(f, "{}", path.display())?,
            None => write!(f, "command line")?,
        }
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
            if let Some(col) = self.column {
                write!(f, ":{col}")?;
            }
        }
        write!(f, ": field `{}`: {}", self.field, self.message)
    }
}

/// 1-based (line, column) of a byte offset in `text`.
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let column = before.rfind('\n').map_or(offset, |nl| offset - nl - 1) + 1;
    (line, column)
}

/// Where and why JSON did not parse: the dotted path of the field at fault, serde_json's
/// message without its position, and the 1-based line and column.
pub struct JsonError {
    pub field: String,
    pub message: String,
    pub line: usize,
    pub column: usize,
}

/// Parses JSON into `T`. The field is the deserialiser's path, or the field a "missing
/// field" message names, or `fallback` when neither names one.
pub fn parse_json<T: serde::de::DeserializeOwned>(
    bytes: &[u8],
    fallback: &str,
) -> Result<T, JsonError> {
    let describe = |path: String, e: serde_json::Error| {
        let full = e.to_string();
        let position = format!(" at line {} column {}", e.line(), e.column());
        let message = full.strip_suffix(&position).unwrap_or(&full).to_string();
        let named = message
            .split('`')
            .nth(1)
            .filter(|_| message.contains("missing field") || message.contains("unknown field"));
        let field = match (path.as_str(), named) {
            ("." | "?", Some(n)) => n.to_string(),
            ("." | "?", None) => fallback.to_string(),
            (p, Some(n)) if message.contains("missing field") => format!("{p}.{n}"),
            (p, _) => p.to_string(),
        };
        JsonError {
            field,
            message,
            line: e.line(),
            column: e.column(),
        }
    };
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        describe(path, e.into_inner())
    })?;
    de.end().map_err(|e| describe(".".into(), e))?;
    Ok(value)
}

/// Reads a whole file, mapping failures to an [`InputError`] on `field`.
pub fn read_to_string(path: &Path, field: &str) -> Result<String, InputError> {
    std::fs::read_to_string(path).map_err(|e| InputError::new(path, field, cannot_read(path, &e)))
}

/// Why `path` cannot be read as an input file (`is a directory, not a file`, `does not
/// exist`), or `None` when it is a file: one wording for every input a file names.
pub fn not_a_file(path: &Path) -> Option<&'static str> {
    if path.is_file() {
        None
    } else if path.is_dir() {
        Some("is a directory, not a file")
    } else {
        Some("does not exist")
    }
}

/// Why a file could not be read, in the user's terms (a directory is not "missing").
pub fn cannot_read(path: &Path, e: &std::io::Error) -> String {
    if path.is_dir() {
        "is a directory, not a file".into()
    } else if e.kind() == std::io::ErrorKind::NotFound {
        "does not exist".into()
    } else {
        format!("cannot read file: {e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_column_counts_from_one() {
        let t = "a = 1\nbb = 2\n";
        assert_eq!(line_column(t, 0), (1, 1));
        assert_eq!(line_column(t, 6), (2, 1));
        assert_eq!(line_column(t, 8), (2, 3));
    }

    #[test]
    fn display_names_file_line_and_field() {
        let e = InputError::new(Path::new("s.toml"), "meals.min_days", "must be >= 1").at(3, 12);
        assert_eq!(
            e.to_string(),
            "s.toml:3:12: field `meals.min_days`: must be >= 1"
        );
    }
}
