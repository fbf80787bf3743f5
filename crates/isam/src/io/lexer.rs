//! Shared line tokenizer for the whitespace-separated text formats (iSAM text, g2o, TORO).
//!
//! A record is one line: a name followed by fields separated by ASCII whitespace. Empty lines and
//! lines whose first non-blank character is `#` are skipped. Fields are numbered from 1, the first
//! field after the record name being field 1; every error is an [`Error::Parse`] carrying the file
//! and the 1-based line number. A record never stores more fields than its format allows: tokens are
//! counted as they are read and reading stops at the first one too many, so a line with millions of
//! numbers is rejected without being held in memory.

use crate::error::{Error, Result};
use std::path::{Path, PathBuf};
use std::str::{FromStr, SplitAsciiWhitespace};

/// The largest id a record may use: keys hold 56-bit indices ([`crate::Key`]); a larger id would
/// silently alias a smaller one.
pub(crate) const MAX_ID: u64 = (1u64 << 56) - 1;

/// How many fields (after the record name) a record accepts.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Arity {
    /// One of these counts, ascending.
    OneOf(&'static [usize]),
    /// Any count in `min..=max`.
    Between(usize, usize),
}

impl Arity {
    fn max(self) -> usize {
        match self {
            Arity::OneOf(c) => c.last().copied().unwrap_or(0),
            Arity::Between(_, max) => max,
        }
    }
    fn accepts(self, n: usize) -> bool {
        match self {
            Arity::OneOf(c) => c.contains(&n),
            Arity::Between(min, max) => (min..=max).contains(&n),
        }
    }
    fn describe(self) -> String {
        match self {
            Arity::OneOf(c) => {
                let parts: Vec<String> = c.iter().map(|n| n.to_string()).collect();
                parts.join(" or ")
            }
            Arity::Between(min, max) => format!("{min} to {max}"),
        }
    }
}

/// A parse error at `line` of `file`.
pub(crate) fn parse_error(file: &Path, line: usize, message: impl Into<String>) -> Error {
    Error::Parse { file: file.to_path_buf(), line, message: message.into() }
}

/// The records of a text: `(line number, record name, remaining tokens)` for every line that is not
/// empty and not a `#` comment. A UTF-8 byte-order mark at the start is skipped, and so is a `#`
/// comment at the end of a record line.
pub(crate) fn records(text: &str) -> impl Iterator<Item = (usize, &str, SplitAsciiWhitespace<'_>)> {
    text.lines().enumerate().filter_map(|(i, line)| {
        let line = if i == 0 { line.strip_prefix('\u{feff}').unwrap_or(line) } else { line };
        let line = line.split('#').next().unwrap_or("");
        let mut tokens = line.split_ascii_whitespace();
        let name = tokens.next()?;
        if name.starts_with('#') {
            return None;
        }
        Some((i + 1, name, tokens))
    })
}

/// Decode file bytes as UTF-8; invalid bytes are a parse error naming their line.
pub(crate) fn decode(file: &Path, bytes: Vec<u8>) -> Result<String> {
    String::from_utf8(bytes).map_err(|e| {
        let valid = e.utf8_error().valid_up_to();
        let line = 1 + e.as_bytes()[..valid].iter().filter(|&&b| b == b'\n').count();
        parse_error(file, line, "the file is not valid UTF-8 text")
    })
}

/// One record with its fields (the tokens after the name).
#[derive(Debug)]
pub(crate) struct Record<'a> {
    /// The file, for errors.
    pub file: &'a Path,
    /// 1-based line number.
    pub line: usize,
    /// The record name.
    pub name: &'a str,
    /// The fields after the name.
    pub fields: Vec<&'a str>,
}

impl<'a> Record<'a> {
    /// Collect the fields of a record, checking their count against `arity` without ever storing
    /// more than the maximum.
    pub fn read(
        file: &'a Path,
        line: usize,
        name: &'a str,
        tokens: SplitAsciiWhitespace<'a>,
        arity: Arity,
    ) -> Result<Record<'a>> {
        let max = arity.max();
        let mut fields = Vec::with_capacity(max.min(64));
        for token in tokens {
            if fields.len() == max {
                return Err(parse_error(
                    file,
                    line,
                    format!("{name} expects {} numbers after the name, got more than {max}", arity.describe()),
                ));
            }
            fields.push(token);
        }
        if !arity.accepts(fields.len()) {
            return Err(parse_error(
                file,
                line,
                format!("{name} expects {} numbers after the name, got {}", arity.describe(), fields.len()),
            ));
        }
        Ok(Record { file, line, name, fields })
    }

    /// A parse error at this record.
    pub fn error(&self, message: impl Into<String>) -> Error {
        parse_error(self.file, self.line, message)
    }

    /// Wrap an error of a constructor (noise model, value) with this record's file and line.
    pub fn wrap(&self, error: Error) -> Error {
        let message = match error {
            Error::InvalidInput(m) => m,
            Error::Parse { message, .. } => message,
            other => other.to_string(),
        };
        self.error(format!("{}: {message}", self.name))
    }

    /// Field `i` (0-based index into `fields`; reported 1-based) as a finite number.
    pub fn num(&self, i: usize) -> Result<f64> {
        let token = self.fields.get(i).copied().unwrap_or("");
        let v = f64::from_str(token)
            .map_err(|_| self.error(format!("field {} '{}' is not a number", i + 1, shown(token))))?;
        if !v.is_finite() {
            return Err(self.error(format!("field {} is not finite ('{}')", i + 1, shown(token))));
        }
        Ok(v)
    }

    /// Fields `start..start + n` as finite numbers.
    pub fn nums(&self, start: usize, n: usize) -> Result<Vec<f64>> {
        (start..start + n).map(|i| self.num(i)).collect()
    }

    /// Field `i` as an id (a non-negative integer below 2⁵⁶, the index range of a [`crate::Key`]).
    pub fn id(&self, i: usize) -> Result<u64> {
        let token = self.fields.get(i).copied().unwrap_or("");
        let id = u64::from_str(token).map_err(|_| {
            self.error(format!("field {} '{}' is not a valid id (ids are non-negative integers)", i + 1, shown(token)))
        })?;
        if id > MAX_ID {
            return Err(self.error(format!("field {} id {id} is too large (ids must be at most {MAX_ID})", i + 1)));
        }
        Ok(id)
    }

    /// Number of fields.
    pub fn len(&self) -> usize {
        self.fields.len()
    }
}

/// A token as shown in a message: whole up to 40 characters, else its start and its length (a 50 MB
/// token is not echoed to the terminal).
pub(crate) fn shown(token: &str) -> String {
    const MAX: usize = 40;
    match token.char_indices().nth(MAX) {
        None => token.to_string(),
        Some((cut, _)) => format!("{}… ({} bytes)", &token[..cut], token.len()),
    }
}

/// The error for a record name the format does not know.
pub(crate) fn unknown_record(file: &Path, line: usize, name: &str, known: &[&str]) -> Error {
    parse_error(file, line, format!("unknown record '{}'; expected one of {}", shown(name), known.join(", ")))
}

/// Check that the diagonal of packed upper-triangular square-root information is positive.
pub(crate) fn check_sqrt_diagonal(record: &Record<'_>, dim: usize, upper: &[f64], first_field: usize) -> Result<()> {
    let mut k = 0;
    for i in 0..dim {
        let v = upper[k];
        if v.is_nan() || v <= 0.0 {
            return Err(record.error(format!(
                "{}: square-root information diagonal entry {} (field {}) is {v}; it must be positive",
                record.name,
                i + 1,
                first_field + k + 1
            )));
        }
        k += dim - i;
    }
    Ok(())
}

/// The display path for in-memory text.
pub(crate) fn text_path(name: &str) -> PathBuf {
    if name.is_empty() {
        PathBuf::from("<input>")
    } else {
        PathBuf::from(name)
    }
}

#[cfg(test)]
mod lenient_tests {
    use super::*;

    #[test]
    fn byte_order_mark_and_trailing_comments_are_accepted_and_long_tokens_cut() {
        let text = "\u{feff}ODOMETRY 0 1 1 0 0 # a comment\n# whole line\nLANDMARK 1 2 3 4 # x\n";
        let names: Vec<(usize, &str, usize)> = records(text).map(|(l, n, t)| (l, n, t.count())).collect();
        assert_eq!(names, vec![(1, "ODOMETRY", 5), (3, "LANDMARK", 4)]);
        let long = "x".repeat(100_000);
        let s = shown(&long);
        assert!(s.len() < 80 && s.contains("100000 bytes"), "{s}");
        assert_eq!(shown("short"), "short");
    }
}
