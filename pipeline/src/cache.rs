//! The disk cache (`--cache DIR`): one artifact file per node key.
//!
//! A cache entry that fails to decode (truncated by a crash, corrupted,
//! written by another format version) is treated as a miss with a warning
//! and overwritten by the recomputed value; it never fails a run.
//!
//! Housekeeping: a hit refreshes its entry's modification time, so that
//! [`DiskCache::trim`] removes the least recently used entries first. Any
//! number of processes may share the directory: writes are atomic
//! (temporary file per writer, then a rename), and an entry removed while
//! another process wants it is only a miss there.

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
            Ok((a, h)) => {
                // Recently used: trimmed last. A failure (a read-only cache) changes nothing else.
                if let Ok(f) = std::fs::File::options().append(true).open(&path) {
                    let _ = f.set_modified(std::time::SystemTime::now());
                }
                Some((a, h.payload_digest))
            }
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

/// What a cache directory holds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Usage {
    /// Entries (`*.avis`).
    pub entries: u64,
    /// Their bytes.
    pub bytes: u64,
}

/// Temporary files of writers older than this are left-overs of a killed
/// process and may be removed; younger ones may still be being written.
const STALE_TEMPORARY: std::time::Duration = std::time::Duration::from_secs(24 * 3600);

impl DiskCache {
    /// The directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Entries with their size and modification time, oldest first (ties by name).
    fn entries(&self) -> std::io::Result<Vec<(std::time::SystemTime, u64, PathBuf)>> {
        let mut out = Vec::new();
        for e in std::fs::read_dir(&self.dir)? {
            let e = e?;
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') || !name.ends_with(".avis") {
                continue;
            }
            // Another process may remove it meanwhile.
            let Ok(meta) = e.metadata() else { continue };
            if meta.is_file() {
                out.push((meta.modified().unwrap_or(std::time::UNIX_EPOCH), meta.len(), e.path()));
            }
        }
        out.sort();
        Ok(out)
    }

    /// How many entries and bytes the cache holds.
    pub fn usage(&self) -> std::io::Result<Usage> {
        let e = self.entries()?;
        Ok(Usage { entries: e.len() as u64, bytes: e.iter().map(|(_, b, _)| b).sum() })
    }

    /// Removes the least recently used entries until at most `max_bytes`
    /// remain (0: all), and writers' temporary files older than a day;
    /// returns what was removed. Safe while other processes use the
    /// directory: an entry already gone is skipped, one removed under a
    /// reader is a miss for it.
    pub fn trim(&self, max_bytes: u64) -> std::io::Result<Usage> {
        let entries = self.entries()?;
        let mut total: u64 = entries.iter().map(|(_, b, _)| b).sum();
        let mut removed = Usage::default();
        for (_, bytes, path) in entries {
            if total <= max_bytes {
                break;
            }
            if std::fs::remove_file(&path).is_ok() {
                removed.entries += 1;
                removed.bytes += bytes;
            }
            total = total.saturating_sub(bytes);
        }
        let now = std::time::SystemTime::now();
        for e in std::fs::read_dir(&self.dir)?.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let stale = e
                .metadata()
                .and_then(|m| m.modified())
                .is_ok_and(|t| now.duration_since(t).is_ok_and(|age| age > STALE_TEMPORARY));
            if name.starts_with('.') && name.contains(".tmp.") && stale {
                let _ = std::fs::remove_file(e.path());
            }
        }
        Ok(removed)
    }
}

/// A cache option that cannot be used.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CacheOptionError {
    /// A size that is not bytes or a number with a unit.
    #[error("{0}: use bytes or a number with K, M, G or T (e.g. 10G)")]
    Size(String),
    /// A negative (or not finite) size.
    #[error("{0}: a size must be ≥ 0")]
    NegativeSize(String),
    /// `--cache auto` with no home to put it in.
    #[error("--cache auto: neither XDG_CACHE_HOME nor HOME is set: give --cache DIR")]
    NoHome,
}

/// Parses a size: bytes, or a number with K, M, G or T (powers of 1024), e.g. `10G`, `1.5G`, `500M`.
pub fn parse_size(s: &str) -> Result<u64, CacheOptionError> {
    let t = s.trim();
    let (num, unit) = match t.char_indices().find(|(_, c)| c.is_ascii_alphabetic()) {
        Some((i, _)) => (&t[..i], t[i..].to_ascii_uppercase()),
        None => (t, String::new()),
    };
    let factor: u64 = match unit.trim_end_matches("IB").trim_end_matches('B') {
        "" => 1,
        "K" => 1 << 10,
        "M" => 1 << 20,
        "G" => 1 << 30,
        "T" => 1 << 40,
        _ => return Err(CacheOptionError::Size(s.into())),
    };
    let v: f64 = num.trim().parse().map_err(|_| CacheOptionError::Size(s.into()))?;
    if !(v.is_finite() && v >= 0.0) {
        return Err(CacheOptionError::NegativeSize(s.into()));
    }
    Ok((v * factor as f64) as u64)
}

/// The per-user cache directory of `--cache auto`: `$XDG_CACHE_HOME/avis`,
/// else `$HOME/.cache/avis`.
pub fn auto_dir() -> Result<PathBuf, CacheOptionError> {
    if let Some(x) = std::env::var_os("XDG_CACHE_HOME").filter(|x| !x.is_empty()) {
        return Ok(PathBuf::from(x).join("avis"));
    }
    match std::env::var_os("HOME").filter(|h| !h.is_empty()) {
        Some(h) => Ok(PathBuf::from(h).join(".cache").join("avis")),
        None => Err(CacheOptionError::NoHome),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_size("10G").unwrap(), 10 << 30);
        assert_eq!(parse_size("1.5g").unwrap(), 3 << 29);
        assert_eq!(parse_size("500MiB").unwrap(), 500 << 20);
        assert_eq!(parse_size("4096").unwrap(), 4096);
        assert!(parse_size("ten").is_err() && parse_size("5X").is_err() && parse_size("-1G").is_err());
    }

    #[test]
    fn trimming_removes_the_least_recently_used_first() {
        let dir = tempfile::tempdir().unwrap();
        let cache = DiskCache::open(dir.path()).unwrap();
        let t0 = std::time::SystemTime::now() - std::time::Duration::from_secs(1000);
        for (i, name) in ["a", "b", "c", "d"].iter().enumerate() {
            let p = dir.path().join(format!("{name}.avis"));
            std::fs::write(&p, vec![0u8; 100]).unwrap();
            let f = std::fs::File::options().append(true).open(&p).unwrap();
            f.set_modified(t0 + std::time::Duration::from_secs(10 * i as u64)).unwrap();
        }
        std::fs::write(dir.path().join(".b.avis.tmp.1.0.0"), b"in flight").unwrap();
        assert_eq!(cache.usage().unwrap(), Usage { entries: 4, bytes: 400 });
        let removed = cache.trim(250).unwrap();
        assert_eq!(removed, Usage { entries: 2, bytes: 200 });
        assert!(!dir.path().join("a.avis").exists() && !dir.path().join("b.avis").exists());
        assert!(dir.path().join("c.avis").exists() && dir.path().join("d.avis").exists());
        assert!(dir.path().join(".b.avis.tmp.1.0.0").exists(), "a young temporary file may be in flight");
        assert_eq!(cache.trim(0).unwrap().entries, 2);
    }
}
