//! Content digests (blake3) for artifacts, params and node keys.
//!
//! Every cache decision in avis is a digest comparison: a node's key is the
//! digest of what determines its output, an artifact's digest is the digest
//! of its encoded payload. Both are 32-byte blake3 hashes, printed as hex.

use serde::{Deserialize, Serialize};
use std::fmt;

/// A 32-byte blake3 digest.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default, Serialize, Deserialize)]
pub struct Digest(pub [u8; 32]);

impl Digest {
    /// Digest of a byte string (a long one hashed on every thread, the
    /// same digest: an artifact file's payload check reads 122 MB for the
    /// default scene's cells).
    pub fn of(bytes: &[u8]) -> Self {
        let mut h = blake3::Hasher::new();
        update_long(&mut h, bytes);
        Digest(*h.finalize().as_bytes())
    }

    /// Lower-case hex, 64 characters.
    pub fn hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }

    /// The first 12 hex characters, for logs and tables.
    pub fn short(&self) -> String {
        self.hex()[..12].to_string()
    }

    /// Parses 64 hex characters.
    pub fn from_hex(s: &str) -> Option<Self> {
        if s.len() != 64 || !s.is_ascii() {
            return None;
        }
        let mut out = [0u8; 32];
        for (i, byte) in out.iter_mut().enumerate() {
            *byte = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).ok()?;
        }
        Some(Digest(out))
    }
}

impl fmt::Debug for Digest {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Digest({})", self.short())
    }
}

impl fmt::Display for Digest {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.hex())
    }
}

/// Slices at least this long are hashed on every thread (blake3's
/// `update_rayon`, which its documentation says pays off from about
/// 128 KiB; 1 MiB keeps the small artifacts on the calling thread).
const PARALLEL: usize = 1 << 20;

/// Appends `bytes` to `h`, a long slice's subtrees hashed on rayon's
/// threads: the same digest (blake3's tree does not depend on them). The
/// interpolation's output is a hundred megabytes a frame, which one
/// thread hashes at about half the speed of two.
fn update_long(h: &mut blake3::Hasher, bytes: &[u8]) {
    if bytes.len() >= PARALLEL {
        h.update_rayon(bytes);
    } else {
        h.update(bytes);
    }
}

/// A blake3 hasher fed through a buffer: callers that write a few bytes at
/// a time (an encoder, a serde walk) would otherwise pay the hasher's
/// per-call cost on every write; it is fast only on long slices. The
/// digest is that of the bytes written, in order, however they were split.
pub(crate) struct BufferedHasher {
    hasher: blake3::Hasher,
    buf: Vec<u8>,
}

impl BufferedHasher {
    /// Buffer size: 64 blake3 chunks, a slice its SIMD path takes whole.
    const BUF: usize = 64 << 10;

    /// An empty hasher.
    pub(crate) fn new() -> Self {
        BufferedHasher { hasher: blake3::Hasher::new(), buf: Vec::with_capacity(Self::BUF) }
    }

    /// Appends `bytes`.
    pub(crate) fn update(&mut self, bytes: &[u8]) {
        if self.buf.len() + bytes.len() > Self::BUF {
            self.hasher.update(&self.buf);
            self.buf.clear();
        }
        if bytes.len() >= Self::BUF {
            update_long(&mut self.hasher, bytes);
        } else {
            self.buf.extend_from_slice(bytes);
        }
    }

    /// The digest of everything appended.
    pub(crate) fn finalize(mut self) -> Digest {
        self.hasher.update(&self.buf);
        Digest(*self.hasher.finalize().as_bytes())
    }
}

/// Incremental digest of a sequence of labelled fields.
///
/// Each field is length-prefixed, so `("ab", "c")` and `("a", "bc")` differ.
pub struct DigestBuilder(blake3::Hasher);

impl DigestBuilder {
    /// Starts a digest in the given domain (e.g. `"avis.node-key.v1"`).
    pub fn new(domain: &str) -> Self {
        let mut b = DigestBuilder(blake3::Hasher::new());
        b.bytes(domain.as_bytes());
        b
    }

    /// Adds a length-prefixed byte string.
    pub fn bytes(&mut self, bytes: &[u8]) -> &mut Self {
        self.0.update(&(bytes.len() as u64).to_le_bytes());
        self.0.update(bytes);
        self
    }

    /// Adds a string.
    pub fn str(&mut self, s: &str) -> &mut Self {
        self.bytes(s.as_bytes())
    }

    /// Adds an integer.
    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }

    /// Adds another digest.
    pub fn digest(&mut self, d: &Digest) -> &mut Self {
        self.bytes(&d.0)
    }

    /// The final digest.
    pub fn finish(&self) -> Digest {
        Digest(*self.0.finalize().as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_round_trip() {
        let d = Digest::of(b"avis");
        assert_eq!(Digest::from_hex(&d.hex()), Some(d));
        assert_eq!(Digest::from_hex("zz"), None);
    }

    /// The parallel path (long slices, however the buffered hasher receives
    /// them) is the serial digest: blake3's tree does not depend on threads.
    #[test]
    fn long_inputs_hash_as_one_thread_would() {
        let bytes: Vec<u8> = (0..3 * PARALLEL + 12_345).map(|i| (i * 7 % 251) as u8).collect();
        let serial = Digest(*blake3::hash(&bytes).as_bytes());
        assert_eq!(Digest::of(&bytes), serial);
        let mut h = BufferedHasher::new();
        h.update(&bytes[..100]);
        h.update(&bytes[100..2 * PARALLEL]);
        h.update(&bytes[2 * PARALLEL..]);
        assert_eq!(h.finalize(), serial);
    }

    #[test]
    fn fields_are_length_prefixed() {
        let a = DigestBuilder::new("t").str("ab").str("c").finish();
        let b = DigestBuilder::new("t").str("a").str("bc").finish();
        assert_ne!(a, b);
    }
}
