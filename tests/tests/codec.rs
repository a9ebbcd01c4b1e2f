//! The artifact codec: round trips of every kind, and a distinct, clear
//! error (never a panic or a huge allocation) for each way a file can be bad.

use avis_pipeline::codec::{self, CodecError, FORMAT_VERSION, MAGIC, Provenance};
use avis_pipeline::{ArtifactKind, Digest};
use avis_tests::one_of_each;
use proptest::prelude::*;

fn provenance() -> Provenance {
    Provenance {
        stage: "test".into(),
        stage_version: 3,
        params_digest: Digest::of(b"params"),
        input_digests: vec![("scene".into(), Digest::of(b"scene"))],
    }
}

#[test]
fn every_kind_round_trips() {
    let all = one_of_each();
    let kinds: Vec<ArtifactKind> = all.iter().map(|a| a.kind()).collect();
    assert_eq!(kinds, ArtifactKind::ALL, "one sample per kind, in tag order");
    for a in &all {
        let bytes = codec::encode(a, &provenance()).unwrap();
        let (back, header) = codec::decode(&bytes).unwrap();
        assert_eq!(header.kind(), a.kind());
        assert_eq!(header.provenance, provenance());
        // Same payload bytes: a lossless round trip, including f32::MAX and denormals.
        assert_eq!(codec::digest_of(&back).unwrap(), codec::digest_of(a).unwrap(), "{}", a.kind().name());
        assert_eq!(back.to_json(), a.to_json());
    }
}

/// The streamed digest is blake3 of the payload bytes, for every kind and
/// for payloads many times the writer's buffer, written a few bytes at a
/// time (the shading points' fields) or in long runs (packed cells, an
/// image's floats).
#[test]
fn streamed_digest_is_the_payload_digest() {
    let mut all = one_of_each();
    for a in all.iter_mut() {
        if let avis_pipeline::artifact::AnyArtifact::ShadingVisibility(v) = a {
            let (points, cells) = (v.points.clone(), v.cells.clone());
            for _ in 0..40_000 {
                v.points.extend_from_slice(&points);
                v.cells.extend_from_slice(&cells);
            }
        }
    }
    all.push(avis_pipeline::artifact::AnyArtifact::Image(avis_tests::gradient(257, 131)));
    let mut largest = 0;
    for a in &all {
        let (payload, _) = codec::payload_of(a).unwrap();
        assert_eq!(codec::digest_of(a).unwrap(), Digest::of(&payload), "{}", a.kind().name());
        largest = largest.max(payload.len());
    }
    assert!(largest > 1 << 20, "the largest payload {largest} B spans many buffers");
}

#[test]
fn files_round_trip_atomically() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.avis");
    for a in one_of_each() {
        codec::write_file(&path, &a, &provenance()).unwrap();
        let (back, _) = codec::read_file(&path).unwrap();
        assert_eq!(back.kind(), a.kind());
    }
    // Only the final file is left: no temporaries.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

fn sample_bytes() -> Vec<u8> {
    codec::encode(&one_of_each()[4], &provenance()).unwrap()
}

#[test]
fn flipped_payload_byte_is_a_digest_mismatch() {
    let mut b = sample_bytes();
    let last = b.len() - 3;
    b[last] ^= 0x40;
    assert!(matches!(codec::decode(&b), Err(CodecError::DigestMismatch { .. })));
}

#[test]
fn truncated_file_is_truncated() {
    let b = sample_bytes();
    assert!(matches!(codec::decode(&b[..b.len() - 10]), Err(CodecError::Truncated { .. })));
    assert!(matches!(codec::decode(&b[..20]), Err(CodecError::Truncated { .. })));
    assert!(matches!(codec::decode(&b[..5]), Err(CodecError::TooShort { len: 5 })));
    assert!(matches!(codec::decode(&[]), Err(CodecError::TooShort { len: 0 })));
}

#[test]
fn wrong_magic_and_version() {
    let mut b = sample_bytes();
    b[0] = b'X';
    assert!(matches!(codec::decode(&b), Err(CodecError::BadMagic { .. })));
    let mut b = sample_bytes();
    b[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    let e = codec::decode(&b).unwrap_err();
    assert!(matches!(e, CodecError::UnsupportedVersion { found, .. } if found == FORMAT_VERSION + 1));
    assert!(e.to_string().contains("version"));
    // A foreign file (a PNG header) is a bad magic, not a panic.
    let png = b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR\0\0\0\x01";
    assert!(matches!(codec::decode(png), Err(CodecError::BadMagic { .. })));
}

#[test]
fn oversized_length_prefixes_do_not_allocate() {
    // Header length prefix far beyond the limit.
    let mut b = sample_bytes();
    b[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(matches!(codec::decode(&b), Err(CodecError::HeaderTooLarge { .. })));
    // A header announcing a huge payload: refused against the limit before any read.
    let a = &one_of_each()[4];
    let ok = codec::encode(a, &provenance()).unwrap();
    let (header, start) = codec::decode_header(&ok).unwrap();
    let huge = codec::Header { payload_len: 1 << 60, ..header };
    let hb = codec::encode_header(&huge).unwrap();
    let mut b = Vec::new();
    b.extend_from_slice(&MAGIC);
    b.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    b.extend_from_slice(&(hb.len() as u32).to_le_bytes());
    b.extend_from_slice(&hb);
    b.extend_from_slice(&ok[start..]);
    assert!(matches!(codec::decode(&b), Err(CodecError::PayloadTooLarge { .. })));
    // Within the limit but longer than the file: truncated.
    assert!(matches!(codec::decode_with_limit(&b, u64::MAX), Err(CodecError::Truncated { .. })));
}

#[test]
fn wrong_kind_is_named() {
    let b = sample_bytes();
    let e = codec::decode_as::<avis_pipeline::artifact::Image>(&b).unwrap_err();
    assert!(matches!(e, CodecError::WrongKind { expected: "Image", found: "LightingSg" }), "{e}");
}

#[test]
fn errors_in_files_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("broken.avis");
    let b = sample_bytes();
    std::fs::write(&path, &b[..b.len() / 2]).unwrap();
    let e = codec::read_file(&path).unwrap_err();
    assert!(e.to_string().contains("broken.avis"), "{e}");
    assert!(matches!(e.root(), CodecError::Truncated { .. }));
}

proptest! {
    /// Any single-byte corruption or truncation decodes to an error or (for
    /// bytes that do not matter, like an unused padding) the same value; never a panic.
    #[test]
    fn corruption_never_panics(pos in 0usize..4096, xor in 1u8..=255, cut in 0usize..4096) {
        let b = sample_bytes();
        let mut c = b.clone();
        let p = pos % c.len();
        c[p] ^= xor;
        let _ = codec::decode(&c);
        let _ = codec::decode(&b[..cut % b.len()]);
    }
}
