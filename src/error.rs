//! Errors about user input: every one names the file (or the flag), the field
//! and what is wrong with it.

use std::path::PathBuf;

/// An error caused by input the user gave: a file, a field in it, or a flag.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{}: {reason}", file.display())]
    Io { file: PathBuf, reason: String },
    /// A file is not well formed at a given line.
    #[error("{}: line {line}: {reason}", file.display())]
    Syntax {
        file: PathBuf,
        line: usize,
        reason: String,
    },
    /// A field of a file is missing or has a bad value.
    #[error("{}: field `{field}`: {reason}", file.display())]
    Field {
        file: PathBuf,
        field: String,
        reason: String,
    },
    /// A command-line value or a parameter is out of range.
    #[error("{name} = {value}: {reason}")]
    Value {
        name: String,
        value: String,
        reason: String,
    },
}

impl Error {
    pub fn field(
        file: impl Into<PathBuf>,
        field: impl Into<String>,
        reason: impl Into<String>,
    ) -> Self {
        Error::Field {
            file: file.into(),
            field: field.into(),
            reason: reason.into(),
        }
    }

    pub fn value(name: impl Into<String>, value: impl ToString, reason: impl Into<String>) -> Self {
        Error::Value {
            name: name.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    pub fn io(file: impl Into<PathBuf>, err: impl std::fmt::Display) -> Self {
        Error::Io {
            file: file.into(),
            reason: err.to_string(),
        }
    }
}

/// Checks that a parameter is finite and strictly positive.
pub fn require_positive(name: &str, value: f64) -> Result<f64, Error> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(Error::value(
            name,
            value,
            "must be a finite number greater than zero",
        ))
    }
}
