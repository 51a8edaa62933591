//! Validation diagnostics that name the file, the JSON path and the offending value.

use std::fmt;

/// How serious a finding is: errors reject the input, warnings are reported only.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    /// Reported, but the input is accepted.
    Warning,
    /// The input is rejected.
    Error,
}

/// One finding about one value in one file.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Diagnostic {
    /// Error or warning.
    pub severity: Severity,
    /// File name as given by the user (or a bundled resource name).
    pub file: String,
    /// JSON path inside the file, e.g. `"7".brick_id` (empty for the whole file).
    pub path: String,
    /// The offending value rendered as JSON (empty when there is no value, e.g. a missing field).
    pub value: String,
    /// What is wrong with it.
    pub message: String,
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sev = match self.severity {
            Severity::Error => "error",
            Severity::Warning => "warning",
        };
        write!(f, "{sev}: {}", self.file)?;
        match (self.path.is_empty(), self.value.is_empty()) {
            (true, _) => write!(f, ": {}", self.message),
            (false, true) => write!(f, ": {}: {}", self.path, self.message),
            (false, false) => write!(f, ": {} = {}: {}", self.path, self.value, self.message),
        }
    }
}

/// An ordered collection of findings; loaders push every problem they find, not only the first.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Diagnostics {
    /// All findings in the order they were found.
    pub items: Vec<Diagnostic>,
}

impl Diagnostics {
    /// An empty collection.
    pub fn new() -> Self {
        Self::default()
    }

    /// Records an error about `value` at `path` in `file`.
    pub fn error(&mut self, file: &str, path: &str, value: impl fmt::Display, message: impl Into<String>) {
        self.push(Severity::Error, file, path, value.to_string(), message.into());
    }

    /// Records a warning about `value` at `path` in `file`.
    pub fn warn(&mut self, file: &str, path: &str, value: impl fmt::Display, message: impl Into<String>) {
        self.push(Severity::Warning, file, path, value.to_string(), message.into());
    }

    fn push(&mut self, severity: Severity, file: &str, path: &str, value: String, message: String) {
        self.items.push(Diagnostic { severity, file: file.to_string(), path: path.to_string(), value, message });
    }

    /// Appends all findings of `other`.
    pub fn extend(&mut self, other: Diagnostics) {
        self.items.extend(other.items);
    }

    /// Number of errors.
    pub fn error_count(&self) -> usize {
        self.items.iter().filter(|d| d.severity == Severity::Error).count()
    }

    /// Number of warnings.
    pub fn warning_count(&self) -> usize {
        self.items.iter().filter(|d| d.severity == Severity::Warning).count()
    }

    /// True when at least one error was found.
    pub fn has_errors(&self) -> bool {
        self.error_count() > 0
    }

    /// Converts into `Err(LoadError)` when there are errors, keeping warnings otherwise.
    pub fn into_result<T>(self, value: T) -> Result<(T, Diagnostics), LoadError> {
        if self.has_errors() {
            Err(LoadError { diagnostics: self })
        } else {
            Ok((value, self))
        }
    }
}

/// Loading failed; carries every finding (errors and warnings).
#[derive(Debug, Clone, thiserror::Error)]
pub struct LoadError {
    /// All findings, at least one of them an error.
    pub diagnostics: Diagnostics,
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.diagnostics.error_count();
        writeln!(f, "{n} error{} found", if n == 1 { "" } else { "s" })?;
        for d in &self.diagnostics.items {
            writeln!(f, "  {d}")?;
        }
        Ok(())
    }
}

/// Renders a JSON path segment for an object key: bare identifiers stay bare, others are quoted.
pub fn key_segment(parent: &str, key: &str) -> String {
    let bare = !key.is_empty()
        && key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        && !key.chars().next().is_some_and(|c| c.is_ascii_digit());
    let seg = if bare { key.to_string() } else { format!("{key:?}") };
    if parent.is_empty() {
        seg
    } else {
        format!("{parent}.{seg}")
    }
}

/// Renders a JSON path segment for an array index.
pub fn index_segment(parent: &str, index: usize) -> String {
    format!("{parent}[{index}]")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_names_file_path_and_value() {
        let mut d = Diagnostics::new();
        d.error(
            "faucet.json",
            &key_segment(&key_segment("", "7"), "brick_id"),
            99,
            "no such brick type in lego_library.json",
        );
        assert_eq!(
            d.items[0].to_string(),
            "error: faucet.json: \"7\".brick_id = 99: no such brick type in lego_library.json"
        );
        assert!(d.has_errors());
    }
}
