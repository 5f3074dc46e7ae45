//! Reading TOML input files (scenarios, protocols, settings fragments, published cells) with
//! errors that name the file, line, column and dotted key: the one place a TOML span or
//! parse error becomes a located [`InputError`], as `csv_input` is for CSV files.
//!
//! Every loader holds a [`TomlSource`] (the file's path and text) and reports through it:
//! `src.error(&value, "meals.min_days", why)`, or [`bail_at!`] to return that error.

use crate::error::{InputError, line_column};
use std::ops::Range;
use std::path::Path;
use toml::Spanned;

/// The dotted key at a byte offset of a TOML text: the key on that line, under the nearest
/// table header above it.
pub(crate) fn key_at(text: &str, offset: usize) -> String {
    let (line_no, _) = line_column(text, offset);
    let lines: Vec<&str> = text.lines().collect();
    let line = lines.get(line_no - 1).copied().unwrap_or("").trim();
    let header = |l: &str| {
        l.trim()
            .trim_start_matches('[')
            .trim_end_matches(']')
            .trim()
            .to_string()
    };
    if line.starts_with('[') {
        return header(line);
    }
    let key = line
        .split('=')
        .next()
        .unwrap_or("")
        .trim()
        .trim_matches('"')
        .to_string();
    let table = lines[..line_no.saturating_sub(1)]
        .iter()
        .rev()
        .find(|l| l.trim_start().starts_with('['))
        .map(|l| header(l));
    match table {
        Some(t) if !key.is_empty() => format!("{t}.{key}"),
        Some(t) => t,
        None if key.is_empty() => "(document)".to_string(),
        None => key,
    }
}

/// A TOML parse or type error, located: the line and column, and the dotted key at fault.
/// A missing key is named as such (`meals.source`, or `arms` at the top level) rather than
/// as whatever key happens to start the table it is missing from.
fn toml_error(path: &Path, text: &str, e: &toml::de::Error) -> InputError {
    let message = crate::error::with_short_quotes(e.message());
    let mut err = InputError::new(path, "(syntax)", message.clone());
    let missing = message
        .strip_prefix("missing field `")
        .and_then(|m| m.split('`').next())
        .map(str::to_string);
    let Some(span) = e.span() else {
        if let Some(m) = missing {
            err.field = m;
        }
        return err;
    };
    match missing {
        // The whole document: no line to point at.
        Some(m) if span.start == 0 => err.field = m,
        Some(m) => {
            let (l, c) = line_column(text, span.start);
            let table = key_at(text, span.start);
            err = err.at(l, c);
            err.field = format!("{table}.{m}");
        }
        None => {
            let (l, c) = line_column(text, span.start);
            err = err.at(l, c);
            err.field = key_at(text, span.start);
        }
    }
    err
}

/// A TOML file being read: where its errors point. Copy, so a loader passes it by value.
#[derive(Clone, Copy, Debug)]
pub(crate) struct TomlSource<'a> {
    pub path: &'a Path,
    pub text: &'a str,
    /// A table every field named is inside (`hazards`: `kind` is reported as
    /// `hazards.kind`); empty for the document.
    table: &'static str,
}

impl<'a> TomlSource<'a> {
    pub fn new(path: &'a Path, text: &'a str) -> Self {
        TomlSource {
            path,
            text,
            table: "",
        }
    }

    /// The same file, naming fields inside `table`.
    pub fn under(self, table: &'static str) -> Self {
        TomlSource { table, ..self }
    }

    fn field(&self, field: &str) -> String {
        if self.table.is_empty() {
            field.to_string()
        } else {
            format!("{}.{field}", self.table)
        }
    }

    /// An error on `field` at a spanned value of the file (file:line:column).
    pub fn error<T>(&self, at_value: &Spanned<T>, field: &str, message: String) -> InputError {
        at(self.path, self.text, at_value, &self.field(field), message)
    }

    /// An error on `field` at a byte range of the file.
    pub fn error_in(&self, span: Range<usize>, field: &str, message: String) -> InputError {
        error_at(self.path, self.text, span, &self.field(field), message)
    }

    /// An error on `field` of the file with nothing to point at (a default value, a key the
    /// file leaves out).
    pub fn error_unplaced(&self, field: &str, message: &str) -> InputError {
        InputError::new(self.path, self.field(field), message)
    }

    /// The file parsed as `T`, or its first parse or type error, located.
    pub fn parse<T: serde::de::DeserializeOwned>(&self) -> Result<T, InputError> {
        toml::from_str(self.text).map_err(|e| toml_error(self.path, self.text, &e))
    }
}

/// Returns (with `?`'s conversion) the error `src.error(at, field, format!(...))`.
#[macro_export]
macro_rules! bail_at {
    ($src:expr, $at:expr, $field:expr, $($message:tt)+) => {
        return Err($src.error($at, $field, format!($($message)+)).into())
    };
}

/// An error on `field` at a spanned value of the file: the one place a TOML span becomes
/// file:line:column.
fn at<T>(
    path: &Path,
    text: &str,
    spanned: &Spanned<T>,
    field: &str,
    message: String,
) -> InputError {
    error_at(path, text, spanned.span(), field, message)
}

/// [`at`] for a bare byte range.
fn error_at(
    path: &Path,
    text: &str,
    span: Range<usize>,
    field: &str,
    message: String,
) -> InputError {
    let e = InputError::new(path, field, message);
    if span.end == 0 {
        // A default value: nothing to point at.
        return e;
    }
    let (l, c) = line_column(text, span.start);
    e.at(l, c)
}

/// The byte offset of `key = ...` in table `[table]` of a TOML text, or of the header
/// `[table.key]` when the key holds a table (for errors found after deserialising into
/// types without spans).
pub(crate) fn key_offset(text: &str, table: &str, key: &str) -> Option<usize> {
    let header = format!("[{table}]");
    let own_header = match table {
        "" => format!("[{key}]"),
        t => format!("[{t}.{key}]"),
    };
    let mut offset = 0;
    let mut in_table = table.is_empty();
    for line in text.split_inclusive('\n') {
        let t = line.trim();
        if t == own_header {
            return Some(offset + line.len() - line.trim_start().len());
        }
        if t.starts_with('[') {
            in_table = t == header;
        } else if in_table
            && t.split('=').next().map(|k| k.trim().trim_matches('"')) == Some(key)
            && t.contains('=')
        {
            return Some(offset + line.len() - line.trim_start().len());
        }
        offset += line.len();
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_at_finds_dotted_keys() {
        let t = "seed = 1\n[meals]\nsource = \"generate\"\nmin_days = 0\n";
        let off = t.find("min_days").unwrap();
        assert_eq!(key_at(t, off), "meals.min_days");
        assert_eq!(key_at(t, 0), "seed");
        assert_eq!(key_at(t, t.find("[meals]").unwrap()), "meals");
    }

    #[test]
    fn key_offset_finds_a_key_in_its_table_only() {
        let t = "a = 1\n[x]\nb = 2\n[y.cells]\n  b = 3\n";
        assert_eq!(
            key_offset(t, "y.cells", "b"),
            Some(t.find("b = 3").unwrap())
        );
        assert_eq!(key_offset(t, "x", "b"), Some(t.find("b = 2").unwrap()));
        assert_eq!(key_offset(t, "", "a"), Some(0));
        assert_eq!(key_offset(t, "x", "c"), None);
        assert_eq!(
            key_offset(t, "y", "cells"),
            Some(t.find("[y.cells]").unwrap())
        );
    }
}
