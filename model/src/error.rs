//! Model-file errors that name the file, the line and the item, and say what to do.

use std::fmt;

/// What kind of problem a model file has; tests match on this.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    Io,
    Syntax,
    UnknownParent,
    Cycle,
    DuplicateName,
    InertiaNotPositiveDefinite,
    TriangleInequality,
    MasslessWithInertia,
    ZeroAxis,
    UnknownCoordinate,
    UnknownSegment,
    NotFinite,
    InvalidValue,
    MultipleParents,
    Unsupported,
    /// The model has no segments.
    NoSegments,
    /// A number outside the physical range of its kind (see `stance_model::limits`), or
    /// beyond the range of a double.
    OutOfRange,
    /// The file is larger than `guard::MAX_FILE_BYTES`.
    TooLarge,
    /// The text nests deeper than `guard::MAX_NESTING`.
    TooDeep,
}

#[derive(Debug, Clone)]
pub struct ModelError {
    pub kind: ErrorKind,
    /// The model file's path as given.
    pub file: String,
    /// 1-based line, where the item could be located.
    pub line: Option<usize>,
    /// The item at fault, e.g. `joint 'knee'`.
    pub item: String,
    pub message: String,
    /// What to do about it.
    pub hint: String,
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(line) => write!(f, "{}:{}: ", self.file, line)?,
            None => write!(f, "{}: ", self.file)?,
        }
        if !self.item.is_empty() {
            write!(f, "{}: ", self.item)?;
        }
        write!(f, "{}", self.message)?;
        if !self.hint.is_empty() {
            write!(f, " ({})", self.hint)?;
        }
        Ok(())
    }
}

impl std::error::Error for ModelError {}

/// Finds the line on which a named item of a section is declared, for error messages.
/// serde_yaml keeps no spans after deserialisation, so this scans the text: the first
/// `name: <item>` line after the line that opens the section.
pub fn locate(text: &str, section: &str, name: &str) -> Option<usize> {
    locate_all(text, section, "name", name).first().copied()
}

/// Every 1-based line of a section on which an item's `key: value` opens the item (or
/// sits on its own line inside it), in file order; e.g. the second entry is where a
/// duplicate name is declared again. Column-0 comments do not end the section.
pub fn locate_all(text: &str, section: &str, key: &str, value: &str) -> Vec<usize> {
    let mut in_section = false;
    let mut found = vec![];
    let prefix = format!("{key}:");
    for (i, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        if trimmed.starts_with('#') {
            continue;
        }
        if !line.starts_with(' ') && !line.starts_with('-') && trimmed.contains(':') {
            in_section = trimmed.starts_with(&format!("{section}:"));
            continue;
        }
        if !in_section {
            continue;
        }
        let body = trimmed.trim_start_matches('-').trim_start();
        let body = body.trim_start_matches('{').trim_start();
        if let Some(rest) = body.strip_prefix(prefix.as_str()) {
            let v = rest.split([',', '#', '}']).next().unwrap_or("").trim();
            let v = v.trim_matches(|c| c == '"' || c == '\'');
            if v == value {
                found.push(i + 1);
            }
        }
    }
    found
}
