//! The disk cache (`--cache DIR`): one artifact file per node key.
//!
//! A cache entry that fails to decode (truncated by a crash, corrupted,
//! written by another format version) is treated as a miss with a warning
//! and overwritten by the recomputed value; it never fails a run.

use crate::artifact::AnyArtifact;
use crate::codec::{self, Provenance};
use crate::digest::Digest;
use std::path::{Path, PathBuf};

/// A directory of cached node outputs.
pub struct DiskCache {
    dir: PathBuf,
}

impl DiskCache {
    /// Opens (creating if needed) a cache directory.
    pub fn open(dir: &Path) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(DiskCache { dir: dir.to_path_buf() })
    }

    fn path(&self, key: &Digest) -> PathBuf {
        self.dir.join(format!("{}.avis", key.hex()))
    }

    /// The cached output for `key`, with its content digest.
    pub fn load(&self, key: &Digest) -> Option<(AnyArtifact, Digest)> {
        let path = self.path(key);
        if !path.exists() {
            return None;
        }
        match codec::read_file(&path) {
            Ok((a, h)) => Some((a, h.payload_digest)),
            Err(e) => {
                tracing::warn!("ignoring unreadable cache entry: {e}");
                None
            }
        }
    }

    /// Stores an output (failures are logged, not fatal: the cache is an optimisation).
    pub fn store(&self, key: &Digest, artifact: &AnyArtifact, provenance: &Provenance) {
        if let Err(e) = codec::write_file(&self.path(key), artifact, provenance) {
            tracing::warn!("cannot write cache entry: {e}");
        }
    }
}
