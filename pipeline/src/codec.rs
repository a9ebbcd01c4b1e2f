//! The artifact file format: one module, so every reader and writer agrees.
//!
//! ```text
//! offset  size  field
//! 0       8     magic  b"AVISART\0"
//! 8       4     format version (u32 LE)
//! 12      4     header length H (u32 LE, ≤ MAX_HEADER_BYTES)
//! 16      H     header (bincode): kind tag, stage, stage version, params
//!               digest, input digests, payload length, payload digest
//! 16 + H  P     payload (bincode 2, standard config) of the artifact
//! ```
//!
//! Decoding checks, in this order and each with its own error: the magic,
//! the version, the header length against [`MAX_HEADER_BYTES`], the header
//! itself, the kind tag, the payload length against the caller's limit (so
//! an oversized length prefix never allocates), the file length against
//! the header's payload length (truncation), the payload digest
//! (corruption) and finally the payload decode.

use crate::artifact::{AnyArtifact, Artifact, ArtifactKind};
use crate::digest::{BufferedHasher, Digest};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The file magic.
pub const MAGIC: [u8; 8] = *b"AVISART\0";
/// The current file format version. 2: the large arrays (cells, SSDF
/// values, image pixels, environment texels) packed as byte strings
/// ([`crate::artifact::packed`]).
pub const FORMAT_VERSION: u32 = 2;
/// Largest accepted header.
pub const MAX_HEADER_BYTES: u32 = 1 << 20;
/// Default largest accepted payload (4 GiB).
pub const DEFAULT_MAX_PAYLOAD: u64 = 4 << 30;

/// bincode configuration of payloads and headers: standard (varint), with
/// a decode limit so that a corrupt length inside a payload cannot claim
/// more memory than the payload could hold.
pub(crate) fn payload_config() -> bincode::config::Configuration<
    bincode::config::LittleEndian,
    bincode::config::Varint,
    bincode::config::Limit<{ 4 << 30 }>,
> {
    bincode::config::standard().with_limit::<{ 4 << 30 }>()
}

/// Provenance written beside the payload.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Provenance {
    /// Stage that produced the artifact (`"source"` for loaded inputs).
    pub stage: String,
    /// Version of that stage.
    pub stage_version: u32,
    /// Digest of the stage's params.
    pub params_digest: Digest,
    /// Digests of the inputs, by slot name, in slot order.
    pub input_digests: Vec<(String, Digest)>,
}

impl Provenance {
    /// Provenance of a value with no producing stage.
    pub fn source(name: &str) -> Self {
        Provenance {
            stage: name.to_string(),
            stage_version: 0,
            params_digest: Digest::default(),
            input_digests: vec![],
        }
    }
}

/// The decoded header of an artifact file.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    /// Tag of the artifact kind.
    pub kind_tag: u16,
    /// Who made it.
    pub provenance: Provenance,
    /// Payload length in bytes.
    pub payload_len: u64,
    /// blake3 of the payload.
    pub payload_digest: Digest,
}

impl Header {
    /// The artifact kind (checked on decode).
    pub fn kind(&self) -> ArtifactKind {
        ArtifactKind::from_tag(self.kind_tag).expect("header kind checked on decode")
    }
}

/// Why an artifact could not be encoded or decoded. Each failure mode is its
/// own variant so that tests (and users) can tell them apart.
#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    /// Shorter than the fixed 16-byte prefix.
    #[error("not an avis artifact: {len} bytes is shorter than the 16-byte prefix")]
    TooShort {
        /// Length of the input.
        len: usize,
    },
    /// The magic is not `AVISART\0`.
    #[error("not an avis artifact: bad magic {found:02x?} (expected \"AVISART\\0\")")]
    BadMagic {
        /// The first 8 bytes.
        found: [u8; 8],
    },
    /// A format version this build does not read.
    #[error(
        "artifact format version {found} is not supported (this build reads version {expected}); re-create it with this avis"
    )]
    UnsupportedVersion {
        /// Version in the file.
        found: u32,
        /// Version this build reads.
        expected: u32,
    },
    /// The header length prefix is implausible.
    #[error("header length {len} exceeds the limit of {limit} bytes: the file is corrupt")]
    HeaderTooLarge {
        /// Claimed length.
        len: u32,
        /// Limit.
        limit: u32,
    },
    /// The header does not decode.
    #[error("corrupt header: {0}")]
    BadHeader(String),
    /// The kind tag is not one this build knows.
    #[error("unknown artifact kind tag {0}")]
    UnknownKind(u16),
    /// The payload length in the header is above the decode limit.
    #[error("payload of {len} bytes exceeds the limit of {limit} bytes")]
    PayloadTooLarge {
        /// Claimed length.
        len: u64,
        /// Limit.
        limit: u64,
    },
    /// The file ends before the payload does.
    #[error("truncated: the header announces {expected} payload bytes but the file holds {found}")]
    Truncated {
        /// Announced length.
        expected: u64,
        /// Present length.
        found: u64,
    },
    /// Bytes follow the payload.
    #[error("{0} unexpected bytes after the payload")]
    TrailingBytes(u64),
    /// The payload's digest differs from the header's.
    #[error("payload digest mismatch (header {expected}, payload {found}): the file is corrupt")]
    DigestMismatch {
        /// Digest in the header.
        expected: Digest,
        /// Digest of the bytes present.
        found: Digest,
    },
    /// The payload has the right digest but does not decode (a writer bug).
    #[error("payload does not decode as {kind}: {message}")]
    BadPayload {
        /// Kind from the header.
        kind: &'static str,
        /// bincode's message.
        message: String,
    },
    /// The artifact is of another kind than the caller wanted.
    #[error("expected a {expected} artifact, found {found}")]
    WrongKind {
        /// Wanted.
        expected: &'static str,
        /// Present.
        found: &'static str,
    },
    /// Encoding failed.
    #[error("cannot encode artifact: {0}")]
    Encode(String),
    /// Reading or writing the file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A decode error, with the file it came from.
    #[error("{path}: {source}")]
    InFile {
        /// The file.
        path: String,
        /// What went wrong.
        source: Box<CodecError>,
    },
}

/// The payload bytes and digest of an artifact (its content digest).
pub fn payload_of(artifact: &AnyArtifact) -> Result<(Vec<u8>, Digest), CodecError> {
    let payload = artifact.encode_payload().map_err(|e| CodecError::Encode(e.to_string()))?;
    let digest = Digest::of(&payload);
    Ok((payload, digest))
}

/// Content digest of an artifact: blake3 of its payload, the payload
/// streamed through the hasher rather than built. The same digest as
/// [`payload_of`]'s without its allocation: the executor digests every
/// stage's output, and the default scene's cells are a 122 MB payload.
pub fn digest_of(artifact: &AnyArtifact) -> Result<Digest, CodecError> {
    let mut w = BufferedHasher::new();
    artifact.encode_payload_into(&mut w).map_err(|e| CodecError::Encode(e.to_string()))?;
    Ok(w.finalize())
}

impl bincode::enc::write::Writer for BufferedHasher {
    fn write(&mut self, bytes: &[u8]) -> Result<(), bincode::error::EncodeError> {
        self.update(bytes);
        Ok(())
    }
}

/// Encodes an artifact with its provenance into file bytes.
pub fn encode(artifact: &AnyArtifact, provenance: &Provenance) -> Result<Vec<u8>, CodecError> {
    let (payload, payload_digest) = payload_of(artifact)?;
    let header = Header {
        kind_tag: artifact.kind().tag(),
        provenance: provenance.clone(),
        payload_len: payload.len() as u64,
        payload_digest,
    };
    let header_bytes = encode_header(&header)?;
    let mut out = Vec::with_capacity(16 + header_bytes.len() + payload.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(header_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(&header_bytes);
    out.extend_from_slice(&payload);
    Ok(out)
}

/// Encodes a header (bincode), as written between the prefix and the payload.
pub fn encode_header(header: &Header) -> Result<Vec<u8>, CodecError> {
    bincode::serde::encode_to_vec(header, payload_config()).map_err(|e| CodecError::Encode(e.to_string()))
}

/// Decodes only the header (cheap: no payload digest or decode).
pub fn decode_header(bytes: &[u8]) -> Result<(Header, usize), CodecError> {
    if bytes.len() < 16 {
        return Err(CodecError::TooShort { len: bytes.len() });
    }
    let magic: [u8; 8] = bytes[..8].try_into().expect("8 bytes");
    if magic != MAGIC {
        return Err(CodecError::BadMagic { found: magic });
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if version != FORMAT_VERSION {
        return Err(CodecError::UnsupportedVersion { found: version, expected: FORMAT_VERSION });
    }
    let header_len = u32::from_le_bytes(bytes[12..16].try_into().expect("4 bytes"));
    if header_len > MAX_HEADER_BYTES {
        return Err(CodecError::HeaderTooLarge { len: header_len, limit: MAX_HEADER_BYTES });
    }
    let end = 16 + header_len as usize;
    if bytes.len() < end {
        return Err(CodecError::Truncated { expected: header_len as u64, found: (bytes.len() - 16) as u64 });
    }
    let cfg = bincode::config::standard().with_limit::<{ MAX_HEADER_BYTES as usize }>();
    let (header, used): (Header, usize) =
        bincode::serde::decode_from_slice(&bytes[16..end], cfg).map_err(|e| CodecError::BadHeader(e.to_string()))?;
    if used != header_len as usize {
        return Err(CodecError::BadHeader(format!("{} unused header bytes", header_len as usize - used)));
    }
    if ArtifactKind::from_tag(header.kind_tag).is_none() {
        return Err(CodecError::UnknownKind(header.kind_tag));
    }
    Ok((header, end))
}

/// Checks file bytes without decoding the artifact: the header, the size
/// limit, the payload's length and its digest. Returns the header and where
/// the payload starts; [`decode_with_limit`] decodes what this accepts.
pub fn check_with_limit(bytes: &[u8], max_payload: u64) -> Result<(Header, usize), CodecError> {
    let (header, start) = decode_header(bytes)?;
    if header.payload_len > max_payload {
        return Err(CodecError::PayloadTooLarge { len: header.payload_len, limit: max_payload });
    }
    let present = (bytes.len() - start) as u64;
    if present < header.payload_len {
        return Err(CodecError::Truncated { expected: header.payload_len, found: present });
    }
    if present > header.payload_len {
        return Err(CodecError::TrailingBytes(present - header.payload_len));
    }
    let found = Digest::of(&bytes[start..]);
    if found != header.payload_digest {
        return Err(CodecError::DigestMismatch { expected: header.payload_digest, found });
    }
    Ok((header, start))
}

/// Decodes file bytes into an artifact and its header, with a payload size limit.
pub fn decode_with_limit(bytes: &[u8], max_payload: u64) -> Result<(AnyArtifact, Header), CodecError> {
    let (header, start) = check_with_limit(bytes, max_payload)?;
    Ok((decode_checked(&header, &bytes[start..])?, header))
}

/// The artifact of a payload that [`check_with_limit`] accepted.
fn decode_checked(header: &Header, payload: &[u8]) -> Result<AnyArtifact, CodecError> {
    let kind = header.kind();
    AnyArtifact::decode_payload(kind, payload)
        .map_err(|e| CodecError::BadPayload { kind: kind.name(), message: e.to_string() })
}

/// Decodes file bytes with the default payload limit.
pub fn decode(bytes: &[u8]) -> Result<(AnyArtifact, Header), CodecError> {
    decode_with_limit(bytes, DEFAULT_MAX_PAYLOAD)
}

/// Decodes file bytes as a specific artifact type.
pub fn decode_as<T: Artifact>(bytes: &[u8]) -> Result<T, CodecError> {
    let (any, _) = decode(bytes)?;
    match T::from_any(&any) {
        Some(v) => Ok(v.clone()),
        None => Err(CodecError::WrongKind { expected: T::KIND.name(), found: any.kind().name() }),
    }
}

/// Writes an artifact file atomically.
pub fn write_file(path: &Path, artifact: &AnyArtifact, provenance: &Provenance) -> Result<Digest, CodecError> {
    let bytes = encode(artifact, provenance)?;
    crate::fsutil::write_atomic(path, &bytes)
        .map_err(|source| CodecError::Io { path: path.display().to_string(), source })?;
    let (header, _) = decode_header(&bytes)?;
    Ok(header.payload_digest)
}

/// Reads and decodes an artifact file; errors name the file.
pub fn read_file(path: &Path) -> Result<(AnyArtifact, Header), CodecError> {
    let file = read_checked(path)?;
    Ok((file.decode()?, file.header))
}

/// An artifact file read and checked (header, size limit, payload length
/// and digest) but not decoded: [`CheckedFile::decode`] decodes it.
pub struct CheckedFile {
    /// The file's header.
    pub header: Header,
    path: String,
    bytes: Vec<u8>,
    start: usize,
}

impl CheckedFile {
    /// The artifact; an error names the file. `avis replay` calls it only
    /// when the replayed output's digest differs from the header's.
    pub fn decode(&self) -> Result<AnyArtifact, CodecError> {
        decode_checked(&self.header, &self.bytes[self.start..])
            .map_err(|e| CodecError::InFile { path: self.path.clone(), source: Box::new(e) })
    }
}

/// Reads an artifact file and checks it as [`check_with_limit`] does (the
/// default limit) without decoding it. Errors name the file.
pub fn read_checked(path: &Path) -> Result<CheckedFile, CodecError> {
    let in_file = |e: CodecError| CodecError::InFile { path: path.display().to_string(), source: Box::new(e) };
    let meta = std::fs::metadata(path).map_err(|source| CodecError::Io { path: path.display().to_string(), source })?;
    // The header bounds the payload; checking the file size first avoids
    // reading a huge foreign file into memory.
    if meta.len() > DEFAULT_MAX_PAYLOAD + MAX_HEADER_BYTES as u64 + 16 {
        return Err(in_file(CodecError::PayloadTooLarge { len: meta.len(), limit: DEFAULT_MAX_PAYLOAD }));
    }
    let bytes = std::fs::read(path).map_err(|source| CodecError::Io { path: path.display().to_string(), source })?;
    let (header, start) = check_with_limit(&bytes, DEFAULT_MAX_PAYLOAD).map_err(in_file)?;
    Ok(CheckedFile { header, path: path.display().to_string(), bytes, start })
}

impl CodecError {
    /// The underlying error, without the file wrapper.
    pub fn root(&self) -> &CodecError {
        match self {
            CodecError::InFile { source, .. } => source.root(),
            e => e,
        }
    }
}
