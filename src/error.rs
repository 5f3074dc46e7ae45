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
        // A field is a key or a column name; one taken from a foreign file (a header) is
        // shown cut, as every quotation of foreign text is.
        let field = if self.field.chars().count() > FIELD_CHARS
            || self.field.chars().any(char::is_control)
        {
            quoted(&self.field)
        } else {
            self.field.clone()
        };
        write!(f, ": field `{field}`: {}", self.message)
    }
}

/// 1-based (line, column) of a byte offset in `text`.
pub(crate) fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let column = before.rfind('\n').map_or(offset, |nl| offset - nl - 1) + 1;
    (line, column)
}

/// Where and why JSON did not parse: the dotted path of the field at fault, serde_json's
/// message without its position, and the 1-based line and column.
pub(crate) struct JsonError {
    pub field: String,
    pub message: String,
    pub line: usize,
    pub column: usize,
}

/// Parses JSON into `T`. The field is the deserialiser's path, or the field a "missing
/// field" message names, or `fallback` when neither names one.
pub(crate) fn parse_json<T: serde::de::DeserializeOwned>(
    bytes: &[u8],
    fallback: &str,
) -> Result<T, JsonError> {
    let describe = |path: String, e: serde_json::Error| {
        let full = e.to_string();
        let position = format!(" at line {} column {}", e.line(), e.column());
        let message = with_short_quotes(full.strip_suffix(&position).unwrap_or(&full));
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

/// Foreign text (a line of a file, a child's reply) as a message quotes it: at most
/// [`QUOTE_CHARS`] characters, control characters shown as escapes, "..." when cut. A
/// message about a file never carries the file's contents (`cohort = "/proc/self/environ"`
/// names the file, not the environment).
pub fn quoted(text: &str) -> String {
    let mut out = String::new();
    for (i, c) in text.chars().enumerate() {
        if i == QUOTE_CHARS {
            out.push_str("...");
            break;
        }
        if is_unprintable(c) {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// The most characters of foreign text a message quotes.
pub(crate) const QUOTE_CHARS: usize = 40;

/// Foreign text made safe to print whole: control characters (terminal escapes, NUL) and
/// the bidirectional overrides that reorder what a terminal shows, as escapes.
pub(crate) fn printable(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        if is_unprintable(c) {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

fn is_unprintable(c: char) -> bool {
    c.is_control() || matches!(c, '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}')
}

/// A parser's message with every `quoted` value in it (a key, a variant, a value taken from
/// the file) cut as [`quoted`] cuts foreign text.
pub(crate) fn with_short_quotes(message: &str) -> String {
    let mut out = String::new();
    for (i, part) in message.split('`').enumerate() {
        if i > 0 {
            out.push('`');
        }
        if i % 2 == 1 {
            out.push_str(&quoted(part));
        } else {
            out.push_str(&printable(part));
        }
    }
    out
}

/// The longest field shown whole (the longest key path of a scenario is far shorter).
const FIELD_CHARS: usize = 80;

/// A number as a message shows it: as typed when that is short (so that `3600.0000001` is
/// not shown as the bound it exceeds), else with six significant digits (`1e300`, not 301
/// digits).
pub fn number(v: f64) -> String {
    let exact = format!("{v}");
    if v == 0.0 || !v.is_finite() || exact.len() <= 20 {
        return exact;
    }
    let rounded: f64 = format!("{v:.5e}").parse().unwrap_or(v);
    if (-4.0..6.0).contains(&rounded.abs().log10().floor()) {
        return format!("{rounded}");
    }
    let text = format!("{rounded:e}");
    let (mantissa, exponent) = text.split_once('e').unwrap_or((&text, "0"));
    format!("{mantissa}e{exponent}")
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
    fn quotes_are_short_and_numbers_have_six_significant_digits() {
        let long = "SECRET=".repeat(40);
        let q = quoted(&long);
        assert!(
            q.chars().count() <= QUOTE_CHARS + 3 && q.ends_with("..."),
            "{q}"
        );
        assert_eq!(quoted("a\tb\n"), "a\\tb\\n");
        assert_eq!(
            printable("\u{1b}]0;owned\u{7}x\u{202e}"),
            "\\u{1b}]0;owned\\u{7}x\\u{202e}"
        );
        let long = format!("unknown variant `{}`, expected `a`", "v".repeat(300));
        let short = with_short_quotes(&long);
        assert!(
            short.len() < 100 && short.ends_with("expected `a`"),
            "{short}"
        );
        assert_eq!(number(1e300), "1e300");
        assert_eq!(number(-2.5e-9), "-0.0000000025");
        assert_eq!(number(-2.5e-30), "-2.5e-30");
        assert_eq!(number(3600.0000001), "3600.0000001");
        assert_eq!(number(1.0 / 3.0), "0.3333333333333333");
        assert_eq!(number(1e-320), "1e-320");
        assert_eq!(number(250.0), "250");
        assert_eq!(number(1234567.0), "1234567");
        assert_eq!(number(1.2345678901234567e25), "1.23457e25");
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
