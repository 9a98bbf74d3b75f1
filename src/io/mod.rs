//! Readers and writers, one file per format. Every reader returns a [`ReadError`] naming the file, the line
//! and the field at fault; nothing is skipped silently.

use std::fmt;
use std::path::{Path, PathBuf};

/// What went wrong, and where.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadError {
    pub file: PathBuf,
    /// 1-based line number, 0 when the error is about the file as a whole.
    pub line: usize,
    /// The field at fault (e.g. `"x"`, `"information[3]"`, `"tag"`), empty when not one field.
    pub field: String,
    pub message: String,
}

impl ReadError {
    pub fn new(
        file: &Path,
        line: usize,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Self {
            file: file.to_path_buf(),
            line,
            field: field.into(),
            message: message.into(),
        }
    }
}

impl fmt::Display for ReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if self.line > 0 {
            write!(f, ":{}", self.line)?;
        }
        if !self.field.is_empty() {
            write!(f, ": field '{}'", self.field)?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for ReadError {}
