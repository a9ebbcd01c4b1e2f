//! Errors of reading and writing files in the formats avis knows (images,
//! exports, reports): which file, which format, and why, as a type a
//! caller can match instead of a message it can only print.

use std::path::{Path, PathBuf};

/// A file that could not be read, decoded, encoded or written.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// The file system refused (open, read, create, rename).
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Bytes that are not a valid file of `format`.
    #[error("cannot decode {format}: {message}")]
    Decode {
        /// The format (`OpenEXR`, `PNG`, …).
        format: &'static str,
        /// The decoder's reason.
        message: String,
    },
    /// A size the file declares that avis refuses to allocate.
    #[error("{format} {what}: more than avis reads ({limit}; a corrupt size field?)")]
    TooLarge {
        /// The format.
        format: &'static str,
        /// What the file declares (`layer of 9000 × 9000 pixels`).
        what: String,
        /// The limit, as a reader should see it.
        limit: String,
    },
    /// The encoder refused.
    #[error("cannot encode {format}: {message}")]
    Encode {
        /// The format.
        format: &'static str,
        /// The encoder's reason.
        message: String,
    },
    /// An output path whose extension names no format avis writes there.
    #[error("unknown {what} format: use {expected}")]
    UnknownExtension {
        /// What is written (`image`).
        what: &'static str,
        /// The extensions that would do.
        expected: &'static str,
    },
    /// Content the format cannot hold (an artifact kind with no such form).
    #[error("{0}")]
    Unsupported(String),
    /// One of the above, in the named file.
    #[error("{}: {source}", path.display())]
    In {
        /// The file.
        path: PathBuf,
        /// What went wrong in it.
        #[source]
        source: Box<FileError>,
    },
}

impl FileError {
    /// `self`, said to be about `path` (an I/O error names its path already).
    pub fn at(self, path: &Path) -> FileError {
        match self {
            e @ (FileError::Io { .. } | FileError::In { .. }) => e,
            e => FileError::In { path: path.into(), source: Box::new(e) },
        }
    }

    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> FileError {
        FileError::Io { path: path.into(), source }
    }
}

/// Writes `bytes` to `path` atomically (`fsutil::write_atomic`), an error naming the file.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), FileError> {
    crate::fsutil::write_atomic(path, bytes).map_err(|e| FileError::io(path, e))
}

/// Reads `path` whole, an error naming the file.
pub fn read_file(path: &Path) -> Result<Vec<u8>, FileError> {
    std::fs::read(path).map_err(|e| FileError::io(path, e))
}
