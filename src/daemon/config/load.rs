//! Reading a configuration file: UTF-8, TOML syntax, the serde schema, then validation; every
//! refusal becomes a [`ConfigError`] naming the file, the line and the field.

use super::field_path::PathSeg;
use super::raw::RawConfig;
use super::settings::Settings;
use std::path::Path;

/// A configuration error: which file, where, what.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: cannot read: {message}")]
    Read { file: String, message: String },
    #[error("{file}:{line}: {field}{sep}{message}", sep = if field.is_empty() { "" } else { ": " })]
    Invalid {
        file: String,
        /// 1-based line, 0 when unknown.
        line: usize,
        field: String,
        message: String,
    },
}

/// Reads and validates a configuration file.
pub fn load(path: &Path) -> Result<Settings, ConfigError> {
    parse(&load_text(path)?, &path.display().to_string())
}

/// A configuration file's text (UTF-8), unvalidated.
pub fn load_text(path: &Path) -> Result<String, ConfigError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| ConfigError::Read {
        file: file.clone(),
        message: e.to_string(),
    })?;
    String::from_utf8(bytes).map_err(|e| ConfigError::Invalid {
        file,
        line: 0,
        field: String::new(),
        message: format!(
            "not UTF-8 (first bad byte at offset {})",
            e.utf8_error().valid_up_to()
        ),
    })
}

/// Parses and validates configuration text; `file` names it in errors.
pub fn parse(text: &str, file: &str) -> Result<Settings, ConfigError> {
    // Fields and messages can quote the file's own keys and names: clipped, so that a
    // mangled file cannot make an error (and the log line showing it) as long as itself.
    let invalid = |line: usize, field: String, message: String| ConfigError::Invalid {
        file: file.to_string(),
        line,
        field: clip(&field, 200),
        message: clip(&message, 500),
    };
    let doc = toml_edit::ImDocument::parse(text).map_err(|e| {
        let line = e.span().map(|s| line_of(text, s.start)).unwrap_or(0);
        invalid(line, String::new(), first_line(e.message()))
    })?;
    let de = toml::Deserializer::new(text);
    let raw: RawConfig = serde_path_to_error::deserialize(de).map_err(|e| {
        let field = e.path().to_string();
        let inner = e.into_inner();
        let line = inner.span().map(|s| line_of(text, s.start)).unwrap_or(0);
        let field = if field == "." { String::new() } else { field };
        invalid(line, field, first_line(inner.message()))
    })?;
    Settings::from_raw(raw).map_err(|(path, message)| {
        let line = span_of(&doc, &path.0)
            .map(|s| line_of(text, s))
            .unwrap_or(0);
        invalid(line, path.to_string(), message)
    })
}

/// At most `max` characters of `text`.
fn clip(text: &str, max: usize) -> String {
    match text.char_indices().nth(max) {
        Some((end, _)) => format!("{}...", &text[..end]),
        None => text.to_owned(),
    }
}

fn first_line(s: &str) -> String {
    s.lines().next().unwrap_or("").trim().to_string()
}

fn line_of(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    text.as_bytes()[..end]
        .iter()
        .filter(|b| **b == b'\n')
        .count()
        + 1
}

/// Byte offset of the item at `path` in the document (the deepest part of it that exists).
fn span_of(doc: &toml_edit::ImDocument<&str>, path: &[PathSeg]) -> Option<usize> {
    let mut item: &toml_edit::Item = doc.as_item();
    let mut best = None;
    for seg in path {
        let next = match seg {
            PathSeg::Key(k) => item.get(k.as_str()),
            PathSeg::Index(i) => item.get(*i),
        };
        match next {
            Some(n) => {
                item = n;
                if let Some(s) = item.span() {
                    best = Some(s.start);
                } else if let Some(s) = item
                    .as_table_like()
                    .and_then(|_| item.as_table())
                    .and_then(|t| t.span())
                {
                    best = Some(s.start);
                }
            }
            None => break,
        }
    }
    best
}
