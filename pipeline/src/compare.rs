//! Numeric comparison of two artifacts of the same kind (replay, parity).
//!
//! Both values are walked field by field (through their serde form); every
//! number is compared, everything else must be equal. This works for every
//! artifact without per-type code. Each value is first flattened (`Flat`):
//! its numbers in order, and a digest of everything else (field and
//! variant names, lengths, strings, flags). Equal digests mean the same
//! structure, and the numbers are compared pairwise; otherwise a walk of
//! both JSON forms finds the first structural difference and its path.
//! (A walk of the JSON forms alone holds every number as a JSON value: for
//! an interpolation output of tens of millions of numbers that is
//! gigabytes, so it runs only to find a structural difference.)

use crate::artifact::AnyArtifact;
use serde_json::Value;

/// The difference between two artifacts.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Diff {
    /// Numbers compared.
    pub values: usize,
    /// Numbers that differ at all.
    pub differing: usize,
    /// Numbers outside `|a − b| ≤ abs + rel·|b|`.
    pub beyond_tolerance: usize,
    /// Largest |a − b|.
    pub max_abs: f64,
    /// Largest |a − b| / max(|a|, |b|).
    pub max_rel: f64,
    /// First structural difference (kind, lengths, non-numeric fields), if any.
    pub structural: Option<String>,
}

impl Diff {
    /// True when structurally equal and every number is within tolerance.
    pub fn within_tolerance(&self) -> bool {
        self.structural.is_none() && self.beyond_tolerance == 0
    }
}

/// The result of [`diff`] for two values known to be equal (their
/// payload digests match): the numbers counted, none compared. A replay
/// of the default scene's interpolation node flattened both outputs' 25 M
/// numbers to compare them (seconds and 400 MB) after its digest had
/// already shown them identical.
pub fn identical(a: &AnyArtifact) -> Diff {
    let mut f = Flat { numbers: Vec::new(), structure: None, count: 0 };
    let _ = a.serialize_with(&mut f);
    Diff { values: f.count, ..Diff::default() }
}

/// Compares `a` (e.g. the replayed value) with `b` (e.g. the dumped one).
pub fn diff(a: &AnyArtifact, b: &AnyArtifact, abs: f64, rel: f64) -> Diff {
    let mut d = Diff::default();
    if a.kind() != b.kind() {
        d.structural = Some(format!("kinds differ: {} vs {}", a.kind().name(), b.kind().name()));
        return d;
    }
    let (fa, fb) = (Flat::of(a), Flat::of(b));
    if fa.structure != fb.structure || fa.numbers.len() != fb.numbers.len() {
        walk(&a.to_json(), &b.to_json(), "", abs, rel, &mut d);
        if d.structural.is_none() {
            d.structural = Some("the structures differ (no path found: a map key or an unnamed variant)".into());
        }
        return d;
    }
    for (&x, &y) in fa.numbers.iter().zip(&fb.numbers) {
        number(x, y, abs, rel, &mut d);
    }
    d
}

/// One number of each side (the same bits, NaN included, are equal).
fn number(x: f64, y: f64, abs: f64, rel: f64, d: &mut Diff) {
    d.values += 1;
    if x != y && x.to_bits() != y.to_bits() {
        d.differing += 1;
        let e = (x - y).abs();
        let scale = x.abs().max(y.abs());
        d.max_abs = d.max_abs.max(e);
        if scale > 0.0 {
            d.max_rel = d.max_rel.max(e / scale);
        }
        if e.is_nan() || e > abs + rel * y.abs() {
            d.beyond_tolerance += 1;
        }
    }
}

/// A value flattened: its numbers in serialization order (as f64; f32
/// values widen exactly) and a digest of the rest of its serde form.
struct Flat {
    numbers: Vec<f64>,
    /// The structure's hash; None when the walk only counts the numbers
    /// (then none is kept and no buffer is allocated).
    structure: Option<crate::digest::BufferedHasher>,
    /// Numbers seen.
    count: usize,
}

impl Flat {
    fn of(a: &AnyArtifact) -> FlatOut {
        let mut f = Flat { numbers: Vec::new(), structure: Some(crate::digest::BufferedHasher::new()), count: 0 };
        // Serializing into a Vec and a hasher cannot fail.
        let _ = a.serialize_with(&mut f);
        let structure = f.structure.expect("this walk hashes the structure").finalize().0;
        FlatOut { numbers: f.numbers, structure }
    }

    fn tag(&mut self, tag: u8, text: &[u8]) {
        let Some(h) = self.structure.as_mut() else {
            return;
        };
        h.update(&[tag]);
        h.update(&(text.len() as u64).to_le_bytes());
        h.update(text);
    }
}

/// [`Flat`] finished.
struct FlatOut {
    numbers: Vec<f64>,
    structure: [u8; 32],
}

/// The flat walk's only error (never raised: serde requires the type).
#[derive(Debug)]
struct FlatError(String);

impl std::fmt::Display for FlatError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for FlatError {}

impl serde::ser::Error for FlatError {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        FlatError(msg.to_string())
    }
}

macro_rules! numbers {
    ($($f:ident: $t:ty),*) => {
        $(fn $f(self, v: $t) -> Result<(), FlatError> {
            self.count += 1;
            if self.structure.is_some() {
                self.numbers.push(v as f64);
            }
            Ok(())
        })*
    };
}

impl serde::Serializer for &mut Flat {
    type Ok = ();
    type Error = FlatError;
    type SerializeSeq = Self;
    type SerializeTuple = Self;
    type SerializeTupleStruct = Self;
    type SerializeTupleVariant = Self;
    type SerializeMap = Self;
    type SerializeStruct = Self;
    type SerializeStructVariant = Self;

    numbers!(serialize_i8: i8, serialize_i16: i16, serialize_i32: i32, serialize_i64: i64, serialize_u8: u8,
        serialize_u16: u16, serialize_u32: u32, serialize_u64: u64, serialize_f32: f32, serialize_f64: f64);

    fn serialize_bool(self, v: bool) -> Result<(), FlatError> {
        self.tag(b'b', &[u8::from(v)]);
        Ok(())
    }
    fn serialize_char(self, v: char) -> Result<(), FlatError> {
        self.tag(b'c', &u32::from(v).to_le_bytes());
        Ok(())
    }
    fn serialize_str(self, v: &str) -> Result<(), FlatError> {
        self.tag(b's', v.as_bytes());
        Ok(())
    }
    fn serialize_bytes(self, v: &[u8]) -> Result<(), FlatError> {
        self.tag(b'y', v);
        Ok(())
    }
    fn serialize_none(self) -> Result<(), FlatError> {
        self.tag(b'n', &[]);
        Ok(())
    }
    fn serialize_some<T: ?Sized + serde::Serialize>(self, v: &T) -> Result<(), FlatError> {
        self.tag(b'S', &[]);
        v.serialize(self)
    }
    fn serialize_unit(self) -> Result<(), FlatError> {
        self.tag(b'u', &[]);
        Ok(())
    }
    fn serialize_unit_struct(self, name: &'static str) -> Result<(), FlatError> {
        self.tag(b'U', name.as_bytes());
        Ok(())
    }
    fn serialize_unit_variant(self, _: &'static str, _: u32, variant: &'static str) -> Result<(), FlatError> {
        self.tag(b'v', variant.as_bytes());
        Ok(())
    }
    fn serialize_newtype_struct<T: ?Sized + serde::Serialize>(self, _: &'static str, v: &T) -> Result<(), FlatError> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: ?Sized + serde::Serialize>(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        v: &T,
    ) -> Result<(), FlatError> {
        self.tag(b'V', variant.as_bytes());
        v.serialize(self)
    }
    fn serialize_seq(self, len: Option<usize>) -> Result<Self, FlatError> {
        self.tag(b'[', &(len.unwrap_or(usize::MAX) as u64).to_le_bytes());
        Ok(self)
    }
    fn serialize_tuple(self, len: usize) -> Result<Self, FlatError> {
        self.tag(b'(', &(len as u64).to_le_bytes());
        Ok(self)
    }
    fn serialize_tuple_struct(self, _: &'static str, len: usize) -> Result<Self, FlatError> {
        self.serialize_tuple(len)
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> Result<Self, FlatError> {
        self.tag(b'V', variant.as_bytes());
        Ok(self)
    }
    fn serialize_map(self, len: Option<usize>) -> Result<Self, FlatError> {
        self.tag(b'{', &(len.unwrap_or(usize::MAX) as u64).to_le_bytes());
        Ok(self)
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Self, FlatError> {
        Ok(self)
    }
    fn serialize_struct_variant(
        self,
        name: &'static str,
        index: u32,
        variant: &'static str,
        len: usize,
    ) -> Result<Self, FlatError> {
        self.serialize_tuple_variant(name, index, variant, len)
    }
}

macro_rules! compound {
    ($($tr:ident :: $m:ident),*) => {
        $(impl serde::ser::$tr for &mut Flat {
            type Ok = ();
            type Error = FlatError;
            fn $m<T: ?Sized + serde::Serialize>(&mut self, v: &T) -> Result<(), FlatError> {
                v.serialize(&mut **self)
            }
            fn end(self) -> Result<(), FlatError> {
                self.tag(b')', &[]);
                Ok(())
            }
        })*
    };
}

compound!(
    SerializeSeq::serialize_element,
    SerializeTuple::serialize_element,
    SerializeTupleStruct::serialize_field,
    SerializeTupleVariant::serialize_field
);

impl serde::ser::SerializeMap for &mut Flat {
    type Ok = ();
    type Error = FlatError;
    fn serialize_key<T: ?Sized + serde::Serialize>(&mut self, k: &T) -> Result<(), FlatError> {
        self.tag(b'k', &[]);
        k.serialize(&mut **self)
    }
    fn serialize_value<T: ?Sized + serde::Serialize>(&mut self, v: &T) -> Result<(), FlatError> {
        v.serialize(&mut **self)
    }
    fn end(self) -> Result<(), FlatError> {
        self.tag(b'}', &[]);
        Ok(())
    }
}

macro_rules! fields {
    ($($tr:ident),*) => {
        $(impl serde::ser::$tr for &mut Flat {
            type Ok = ();
            type Error = FlatError;
            fn serialize_field<T: ?Sized + serde::Serialize>(&mut self, key: &'static str, v: &T) -> Result<(), FlatError> {
                self.tag(b'f', key.as_bytes());
                v.serialize(&mut **self)
            }
            fn end(self) -> Result<(), FlatError> {
                self.tag(b'}', &[]);
                Ok(())
            }
        })*
    };
}

fields!(SerializeStruct, SerializeStructVariant);

fn walk(a: &Value, b: &Value, path: &str, abs: f64, rel: f64, d: &mut Diff) {
    if d.structural.is_some() {
        return;
    }
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            number(x.as_f64().unwrap_or(f64::NAN), y.as_f64().unwrap_or(f64::NAN), abs, rel, d);
        }
        (Value::Array(x), Value::Array(y)) => {
            if x.len() != y.len() {
                d.structural = Some(format!("{path}: lengths differ ({} vs {})", x.len(), y.len()));
                return;
            }
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                walk(p, q, &format!("{path}[{i}]"), abs, rel, d);
            }
        }
        (Value::Object(x), Value::Object(y)) => {
            for (k, p) in x {
                match y.get(k) {
                    Some(q) => walk(p, q, &format!("{path}.{k}"), abs, rel, d),
                    None => {
                        d.structural = Some(format!("{path}.{k}: missing on one side"));
                        return;
                    }
                }
            }
        }
        _ if a == b => {}
        _ => d.structural = Some(format!("{path}: {a} vs {b}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::artifact::{Cell, CellBoundary, Image, ShadingPoint, ShadingVisibility};
    use glam::Vec3;

    fn visibility(boundary: CellBoundary, k: f32) -> AnyArtifact {
        let point = ShadingPoint {
            pixel: 3,
            weight: 1.0,
            object: 0,
            position: Vec3::new(0.5, k, 0.0),
            normal: Vec3::Y,
            uv: [0.0; 2],
            footprint: 0.0,
            first_cell: 0,
            cell_count: 2,
            traced_own_map: false,
        };
        let cells = vec![
            Cell { phi: [0.0, 0.5], theta: [0.1, 0.4], boundary },
            Cell { phi: [0.5, 1.0], theta: [0.1, 0.4], boundary: CellBoundary::Occluded },
        ];
        AnyArtifact::ShadingVisibility(ShadingVisibility { width: 4, height: 2, points: vec![point], cells })
    }

    /// Numbers compare pairwise and are counted as the JSON walk counts
    /// them; the same bits are equal (NaN too).
    #[test]
    fn numbers_compare_pairwise() {
        let line = |k| CellBoundary::Line { k, b: 0.2, visible_below: true };
        let (a, b) = (visibility(line(0.25), 1.0), visibility(line(0.5), 1.0));
        let mut json = Diff::default();
        walk(&a.to_json(), &b.to_json(), "", 0.0, 0.0, &mut json);
        let d = diff(&a, &b, 0.0, 0.0);
        assert_eq!(d, json, "flat and JSON walks agree");
        assert_eq!((d.differing, d.beyond_tolerance, d.max_abs), (1, 1, 0.25));
        assert!(d.values > 20 && d.structural.is_none(), "{d:?}");
        let nan = |v: f32| AnyArtifact::Image(Image { width: 1, height: 1, pixels: vec![[v, 1.0, 2.0]] });
        let same = diff(&nan(f32::NAN), &nan(f32::NAN), 0.0, 0.0);
        assert_eq!((same.values, same.differing), (5, 0), "width, height and three channels");
        assert!(diff(&nan(1.0), &nan(f32::NAN), 1.0, 1.0).beyond_tolerance == 1);
    }

    /// Two equal values' diff and [`identical`]'s agree: the same count, nothing differing.
    #[test]
    fn identical_counts_what_diff_compares() {
        let a = visibility(CellBoundary::Line { k: 0.25, b: 0.2, visible_below: true }, 1.0);
        let d = diff(&a, &a, 0.0, 0.0);
        assert_eq!(identical(&a), d);
        assert!(d.values > 20 && d.differing == 0, "{d:?}");
    }

    /// A structural difference (a flag, a variant, a length) is reported
    /// with its path, not as numbers.
    #[test]
    fn structure_differences_name_their_path() {
        let flag = |v| CellBoundary::Line { k: 0.25, b: 0.2, visible_below: v };
        let d = diff(&visibility(flag(true), 1.0), &visibility(flag(false), 1.0), 0.0, 0.0);
        let msg = d.structural.expect("a structural difference");
        assert!(msg.contains("cells[0]") && msg.contains("visible_below"), "{msg}");
        let d = diff(
            &visibility(flag(true), 1.0),
            &visibility(CellBoundary::Meridian { c: 0.3, visible_left: true }, 1.0),
            0.0,
            0.0,
        );
        assert!(d.structural.expect("a variant").contains("cells[0]"));
        let img = |n: usize| AnyArtifact::Image(Image { width: n as u32, height: 1, pixels: vec![[0.0; 3]; n] });
        let d = diff(&img(2), &img(3), 0.0, 0.0);
        assert!(d.structural.is_some() && !d.within_tolerance());
    }
}
