//! Scene errors: every one names the file, and where it can the line and key.

use std::fmt;

/// A problem with a scene or one of the files it references.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneError {
    /// The file at fault (the scene file, a mesh, a map, a texture).
    pub file: String,
    /// 1-based line in `file`, when known.
    pub line: Option<usize>,
    /// The key at fault, as a TOML path (`render.width`, `objects[2].mesh`).
    pub key: Option<String>,
    /// What is wrong and, where possible, what to do.
    pub message: String,
}

impl SceneError {
    /// An error about a whole file.
    pub fn file(file: impl Into<String>, message: impl Into<String>) -> Self {
        SceneError { file: file.into(), line: None, key: None, message: message.into() }
    }
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        if let Some(key) = &self.key {
            write!(f, ": `{key}`")?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for SceneError {}
