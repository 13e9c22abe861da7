use std::path::{Path, PathBuf};

/// What went wrong reading user data; always names the file, and the line
/// and field where there is one.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}:{line}: field `{field}`: {why}", path.display())]
    Field {
        path: PathBuf,
        line: usize,
        field: String,
        why: String,
    },
    #[error("{}:{line}: {why}", path.display())]
    Line {
        path: PathBuf,
        line: usize,
        why: String,
    },
    #[error("{}: {why}", path.display())]
    File { path: PathBuf, why: String },
    #[error("{}: {source}", path.display())]
    Image {
        path: PathBuf,
        source: image::ImageError,
    },
}

impl DataError {
    pub fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |source| Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
    pub fn field(
        path: &Path,
        line: usize,
        field: impl Into<String>,
        why: impl Into<String>,
    ) -> Self {
        Self::Field {
            path: path.to_path_buf(),
            line,
            field: field.into(),
            why: why.into(),
        }
    }
    pub fn line(path: &Path, line: usize, why: impl Into<String>) -> Self {
        Self::Line {
            path: path.to_path_buf(),
            line,
            why: why.into(),
        }
    }
    pub fn file(path: &Path, why: impl Into<String>) -> Self {
        Self::File {
            path: path.to_path_buf(),
            why: why.into(),
        }
    }
}

/// Parses a number, naming the field on failure.
pub(crate) fn number(path: &Path, line: usize, field: &str, text: &str) -> Result<f64, DataError> {
    let v: f64 = text
        .trim()
        .parse()
        .map_err(|_| DataError::field(path, line, field, format!("{text:?} is not a number")))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(DataError::field(
            path,
            line,
            field,
            format!("{text:?} is not finite"),
        ))
    }
}

/// Reads a text file, or says which file could not be read.
pub(crate) fn read_text(path: &Path) -> Result<String, DataError> {
    std::fs::read_to_string(path).map_err(DataError::io(path))
}

/// Lines with any CR before the LF removed (CRLF and LF both accepted),
/// numbered from 1, blank lines skipped.
pub(crate) fn lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.split('\n')
        .enumerate()
        .map(|(i, l)| (i + 1, l.strip_suffix('\r').unwrap_or(l)))
        .filter(|(_, l)| !l.trim().is_empty())
}
