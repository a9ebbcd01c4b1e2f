//! File-system helpers: atomic writes, so that nothing already written is
//! left half-overwritten when a run fails or is interrupted.

use std::io::Write;
use std::path::Path;

/// A name part no other writer uses at the same time: the process id, a
/// per-process counter (threads of one process), and the clock's
/// nanoseconds mixed in (processes on other hosts sharing a network file
/// system may have the same pid).
fn writer_tag() -> String {
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
    format!("{}.{n}.{nanos:x}", std::process::id())
}

/// Writes `bytes` to `path` through a temporary file in the same directory
/// (named per writer) and a rename: readers see the old file or the new
/// one, never a mix, and concurrent writers of one path (threads, or
/// processes sharing a cache directory, even on a network file system)
/// never write into each other's temporary file; the last rename wins, and
/// writers of one cache entry write the same bytes.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir)?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    let tmp = dir.join(format!(".{name}.tmp.{}", writer_tag()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
