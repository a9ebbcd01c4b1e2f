//! Packed binary forms of the artifacts' large arrays.
//!
//! serde writes a `Vec<f32>` or a `Vec<Cell>` one field at a time: for the
//! default scene's 4.4 M cells some 35 M encoder calls in the digest the
//! executor takes of every output, a large share of a warm frame. In
//! binary formats (bincode: `is_human_readable()` false) these arrays are
//! written instead as little-endian byte strings — floats as they lie in
//! memory, cells as fixed 26-byte records in blobs of [`CELLS_PER_BLOB`] —
//! which the encoder copies and the hasher reads at memory speed. Human-
//! readable formats (JSON export, the replay's structural comparison) see
//! the plain sequences, field by field, as before.

use super::shading_visibility::{Cell, CellBoundary};
use serde::de::{SeqAccess, Visitor};
use serde::ser::SerializeSeq;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;

/// Arrays of f32 or of fixed arrays of f32 (`Vec<f32>`, `Vec<[f32; 3]>`;
/// `T` must be made of f32s): a byte string of the values, little-endian,
/// in binary formats. Use as `#[serde(with = "packed::floats")]`.
pub mod floats {
    use super::*;

    /// Serializes `values` (see the module doc).
    pub fn serialize<T, S>(values: &[T], s: S) -> Result<S::Ok, S::Error>
    where
        T: bytemuck::Pod + Serialize,
        S: Serializer,
    {
        if s.is_human_readable() {
            return values.serialize(s);
        }
        let floats: &[f32] = bytemuck::cast_slice(values);
        if cfg!(target_endian = "little") {
            s.serialize_bytes(bytemuck::cast_slice(floats))
        } else {
            let bytes: Vec<u8> = floats.iter().flat_map(|x| x.to_le_bytes()).collect();
            s.serialize_bytes(&bytes)
        }
    }

    /// Deserializes what [`serialize`] wrote: in binary formats a byte
    /// string whose length is a whole number of values.
    pub fn deserialize<'de, T, D>(d: D) -> Result<Vec<T>, D::Error>
    where
        T: bytemuck::Pod + Deserialize<'de>,
        D: Deserializer<'de>,
    {
        if d.is_human_readable() {
            return Vec::<T>::deserialize(d);
        }
        d.deserialize_bytes(BytesVisitor(|bytes: &[u8]| {
            let size = std::mem::size_of::<T>();
            if !bytes.len().is_multiple_of(size) {
                return Err(UnpackError::ArrayLength { bytes: bytes.len(), size });
            }
            let mut out = vec![T::zeroed(); bytes.len() / size];
            let floats: &mut [f32] = bytemuck::cast_slice_mut(&mut out);
            for (x, c) in floats.iter_mut().zip(bytes.chunks_exact(4)) {
                *x = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
            }
            Ok(out)
        }))
    }
}

/// Cells per blob of [`cells`]: 1.7 MB of records, each blob packed into
/// one of [`PACK_WINDOW`] reused buffers and handed to the encoder (no
/// payload-sized copy).
pub const CELLS_PER_BLOB: usize = 1 << 16;

/// Blobs of [`cells`] packed at once on rayon's threads (8 × 1.7 MB of buffers).
pub const PACK_WINDOW: usize = 8;

/// Bytes of one packed cell: φ0, φ1, θ0, θ1 (f32), the boundary's tag (u8:
/// 0 visible, 1 occluded, 2 line, 3 meridian), its two numbers (k, b or
/// c, 0) and its side flag (u8).
pub const CELL_BYTES: usize = 26;

/// `Vec<Cell>`: in binary formats a sequence of byte strings of up to
/// [`CELLS_PER_BLOB`] packed cells. Use as `#[serde(with = "packed::cells")]`.
pub mod cells {
    use super::*;

    /// Serializes `cells` (see the module doc).
    pub fn serialize<S: Serializer>(cells: &[Cell], s: S) -> Result<S::Ok, S::Error> {
        if s.is_human_readable() {
            return cells.serialize(s);
        }
        use rayon::prelude::*;
        let blobs: Vec<&[Cell]> = cells.chunks(CELLS_PER_BLOB).collect();
        let mut seq = s.serialize_seq(Some(blobs.len()))?;
        // A window of blobs packed on rayon's threads into reused buffers,
        // then handed to the encoder in order: the same bytes as packing
        // one by one (the interpolation output's digest, module doc above).
        let mut bufs: Vec<Vec<u8>> = vec![Vec::new(); PACK_WINDOW.min(blobs.len())];
        for window in blobs.chunks(PACK_WINDOW) {
            bufs.par_iter_mut().zip(window.par_iter()).for_each(|(buf, blob)| {
                buf.clear();
                buf.reserve(blob.len() * CELL_BYTES);
                for c in blob.iter() {
                    pack(c, buf);
                }
            });
            for buf in &bufs[..window.len()] {
                seq.serialize_element(&Bytes(buf))?;
            }
        }
        seq.end()
    }

    /// Deserializes what [`serialize`] wrote; a record with an unknown tag
    /// or side flag, or a blob that is not whole records, is an error
    /// naming it.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Cell>, D::Error> {
        if d.is_human_readable() {
            return Vec::<Cell>::deserialize(d);
        }
        d.deserialize_seq(BlobsVisitor)
    }

    struct BlobsVisitor;

    impl<'de> Visitor<'de> for BlobsVisitor {
        type Value = Vec<Cell>;

        fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            f.write_str("a sequence of packed-cell byte strings")
        }

        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<Cell>, A::Error> {
            let mut out = Vec::new();
            while let Some(blob) = seq.next_element::<CellBlob>()? {
                out.extend_from_slice(&blob.0);
            }
            Ok(out)
        }
    }
}

fn pack(c: &Cell, out: &mut Vec<u8>) {
    let (tag, a, b, flag) = match c.boundary {
        CellBoundary::Visible => (0u8, 0.0f32, 0.0f32, false),
        CellBoundary::Occluded => (1, 0.0, 0.0, false),
        CellBoundary::Line { k, b, visible_below } => (2, k, b, visible_below),
        CellBoundary::Meridian { c, visible_left } => (3, c, 0.0, visible_left),
    };
    let mut r = [0u8; CELL_BYTES];
    for (i, x) in [c.phi[0], c.phi[1], c.theta[0], c.theta[1]].iter().enumerate() {
        r[4 * i..4 * i + 4].copy_from_slice(&x.to_le_bytes());
    }
    r[16] = tag;
    r[17..21].copy_from_slice(&a.to_le_bytes());
    r[21..25].copy_from_slice(&b.to_le_bytes());
    r[25] = flag as u8;
    out.extend_from_slice(&r);
}

/// Why a packed blob (cells or a float array) does not read back.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
enum UnpackError {
    /// A float array whose length is not a whole number of values.
    #[error("a packed float array of {bytes} bytes is not a whole number of {size}-byte values")]
    ArrayLength { bytes: usize, size: usize },
    /// A length that is not a whole number of cells.
    #[error("a cell blob of {0} bytes is not a whole number of {CELL_BYTES}-byte cells")]
    Length(usize),
    /// A side flag other than 0 or 1.
    #[error("cell {cell} of a blob of {cells}: side flag {flag} is neither 0 nor 1")]
    Flag { cell: usize, cells: usize, flag: u8 },
    /// A boundary tag past the four kinds.
    #[error(
        "cell {cell} of a blob of {cells}: boundary tag {tag} is not 0 (visible), 1 (occluded), 2 (line) or 3 (meridian)"
    )]
    Tag { cell: usize, cells: usize, tag: u8 },
}

/// Cell `cell` of a blob of `cells`, from its bytes.
fn unpack(r: &[u8], cell: usize, cells: usize) -> Result<Cell, UnpackError> {
    let f = |i: usize| f32::from_le_bytes([r[i], r[i + 1], r[i + 2], r[i + 3]]);
    let flag = match r[25] {
        0 => false,
        1 => true,
        flag => return Err(UnpackError::Flag { cell, cells, flag }),
    };
    let (a, b) = (f(17), f(21));
    let boundary = match r[16] {
        0 => CellBoundary::Visible,
        1 => CellBoundary::Occluded,
        2 => CellBoundary::Line { k: a, b, visible_below: flag },
        3 => CellBoundary::Meridian { c: a, visible_left: flag },
        tag => return Err(UnpackError::Tag { cell, cells, tag }),
    };
    Ok(Cell { phi: [f(0), f(4)], theta: [f(8), f(12)], boundary })
}

/// A byte slice that serializes as a byte string (serde serializes a
/// `&[u8]` as a sequence of u8s).
struct Bytes<'a>(&'a [u8]);

impl Serialize for Bytes<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(self.0)
    }
}

/// One blob of packed cells, unpacked.
struct CellBlob(Vec<Cell>);

impl<'de> Deserialize<'de> for CellBlob {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_bytes(BytesVisitor(|b: &[u8]| {
            if !b.len().is_multiple_of(CELL_BYTES) {
                return Err(UnpackError::Length(b.len()));
            }
            let cells = b.len() / CELL_BYTES;
            b.chunks_exact(CELL_BYTES).enumerate().map(|(i, r)| unpack(r, i, cells)).collect::<Result<Vec<Cell>, _>>()
        }))
        .map(CellBlob)
    }
}

/// Reads a byte string (borrowed or owned) through `F`, whose message
/// becomes the deserializer's error.
struct BytesVisitor<F>(F);

impl<'de, V, F: FnOnce(&[u8]) -> Result<V, UnpackError>> Visitor<'de> for BytesVisitor<F> {
    type Value = V;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a byte string")
    }

    fn visit_bytes<E: serde::de::Error>(self, v: &[u8]) -> Result<V, E> {
        (self.0)(v).map_err(E::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::artifact::{AnyArtifact, Image, ShadingVisibility};

    fn cells(n: usize) -> Vec<Cell> {
        (0..n)
            .map(|i| {
                let x = i as f32 * 1e-3;
                let boundary = match i % 4 {
                    0 => CellBoundary::Visible,
                    1 => CellBoundary::Occluded,
                    2 => CellBoundary::Line { k: -x, b: f32::MIN_POSITIVE / 4.0, visible_below: i % 8 == 2 },
                    _ => CellBoundary::Meridian { c: x, visible_left: i % 8 == 3 },
                };
                Cell { phi: [x, x + 0.5], theta: [f32::MAX, -0.0], boundary }
            })
            .collect()
    }

    fn visibility(n: usize) -> AnyArtifact {
        AnyArtifact::ShadingVisibility(ShadingVisibility { width: 1, height: 1, points: vec![], cells: cells(n) })
    }

    /// Every boundary kind, a denormal, −0 and f32::MAX, across blob
    /// boundaries and past one window of blobs packed in parallel: the
    /// decoded cells are the encoded ones, bit for bit, in order.
    #[test]
    fn cells_round_trip_across_blobs() {
        for n in [0, 1, CELLS_PER_BLOB, CELLS_PER_BLOB + 3, PACK_WINDOW * CELLS_PER_BLOB + 5] {
            let a = visibility(n);
            let bytes = a.encode_payload().unwrap();
            let back = AnyArtifact::decode_payload(a.kind(), &bytes).unwrap();
            let (AnyArtifact::ShadingVisibility(x), AnyArtifact::ShadingVisibility(y)) = (&a, &back) else {
                unreachable!()
            };
            assert_eq!(x.cells.len(), y.cells.len());
            for (p, q) in x.cells.iter().zip(&y.cells) {
                assert_eq!(format!("{p:?}"), format!("{q:?}"));
                assert_eq!(p.theta[1].to_bits(), q.theta[1].to_bits());
            }
        }
    }

    /// A record whose tag or side flag is not one of the encoder's is a
    /// decode error that says what it found, never a wrong cell.
    #[test]
    fn a_bad_cell_record_is_an_error_naming_it() {
        let a = visibility(3);
        let good = a.encode_payload().unwrap();
        // The payload ends with the one blob's three records.
        let last = good.len() - CELL_BYTES;
        let mut bad = good.clone();
        bad[last + 16] = 9;
        let e = AnyArtifact::decode_payload(a.kind(), &bad).unwrap_err().to_string();
        assert!(e.contains("cell 2 of a blob of 3") && e.contains("boundary tag 9"), "{e}");
        let mut bad = good.clone();
        bad[last + 25] = 2;
        let e = AnyArtifact::decode_payload(a.kind(), &bad).unwrap_err().to_string();
        assert!(e.contains("side flag 2"), "{e}");
    }

    /// JSON (human-readable) keeps the plain form: cells as objects, pixels
    /// as arrays of three numbers.
    #[test]
    fn json_sees_the_plain_sequences() {
        let AnyArtifact::ShadingVisibility(v) = visibility(2) else { unreachable!() };
        let j = serde_json::to_value(&v).unwrap();
        assert_eq!(j["cells"][1]["boundary"], serde_json::json!("Occluded"));
        let back: ShadingVisibility = serde_json::from_value(j).unwrap();
        assert_eq!(back.cells.len(), 2);
        let img = Image { width: 2, height: 1, pixels: vec![[1.0, 2.0, 3.0], [0.5, 0.25, 0.125]] };
        let j = serde_json::to_value(&img).unwrap();
        assert_eq!(j["pixels"][1], serde_json::json!([0.5, 0.25, 0.125]));
        assert_eq!(serde_json::from_value::<Image>(j).unwrap(), img);
    }

    /// A float array whose byte length is not whole values is an error.
    #[test]
    fn a_ragged_float_array_is_an_error() {
        let img = AnyArtifact::Image(Image { width: 1, height: 1, pixels: vec![[1.0, 2.0, 3.0]] });
        let mut bytes = img.encode_payload().unwrap();
        // width, height, then the byte string's length (12) and its bytes: shorten it by 4.
        let len_at = bytes.len() - 13;
        assert_eq!(bytes[len_at], 12);
        bytes[len_at] = 8;
        bytes.truncate(bytes.len() - 4);
        let e = AnyArtifact::decode_payload(img.kind(), &bytes).unwrap_err().to_string();
        assert!(e.contains("not a whole number of 12-byte values"), "{e}");
    }
}
