//! Where a scene's referenced files come from: the file system (paths
//! relative to the scene file) or a table of embedded files (the built-in
//! default scene, so `avis render` works from any directory).

use std::path::PathBuf;

/// Resolves the relative paths a scene file names.
pub trait Resources: Send + Sync {
    /// The bytes of `rel` (relative to the scene file).
    fn read(&self, rel: &str) -> Result<Vec<u8>, String>;
    /// How to name `rel` in messages (the full path).
    fn describe(&self, rel: &str) -> String;
    /// A file-system path for `rel`, where one exists (glTF with external buffers needs it).
    fn path(&self, rel: &str) -> Option<PathBuf>;
}

/// Files relative to a directory.
pub struct FsResources {
    /// The scene file's directory.
    pub base: PathBuf,
}

impl Resources for FsResources {
    fn read(&self, rel: &str) -> Result<Vec<u8>, String> {
        std::fs::read(self.base.join(rel)).map_err(|e| match e.kind() {
            std::io::ErrorKind::NotFound => "file not found (paths are relative to the scene file)".to_string(),
            _ => e.to_string(),
        })
    }
    fn describe(&self, rel: &str) -> String {
        self.base.join(rel).display().to_string()
    }
    fn path(&self, rel: &str) -> Option<PathBuf> {
        Some(self.base.join(rel))
    }
}

/// Files compiled into the binary.
pub struct EmbeddedResources {
    /// (relative path, bytes).
    pub files: &'static [(&'static str, &'static [u8])],
}

impl Resources for EmbeddedResources {
    fn read(&self, rel: &str) -> Result<Vec<u8>, String> {
        self.files
            .iter()
            .find(|(p, _)| *p == rel)
            .map(|(_, b)| b.to_vec())
            .ok_or_else(|| "not one of the built-in scene's files".to_string())
    }
    fn describe(&self, rel: &str) -> String {
        format!("<built-in>/{rel}")
    }
    fn path(&self, _rel: &str) -> Option<PathBuf> {
        None
    }
}
