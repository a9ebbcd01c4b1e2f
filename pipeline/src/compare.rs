//! Numeric comparison of two artifacts of the same kind (replay, parity).
//!
//! Both values are walked field by field (through their serde form); every
//! number is compared, everything else must be equal. This works for every
//! artifact without per-type code, at the cost of speed, which replay and
//! parity tests can afford.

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

/// Compares `a` (e.g. the replayed value) with `b` (e.g. the dumped one).
pub fn diff(a: &AnyArtifact, b: &AnyArtifact, abs: f64, rel: f64) -> Diff {
    let mut d = Diff::default();
    if a.kind() != b.kind() {
        d.structural = Some(format!("kinds differ: {} vs {}", a.kind().name(), b.kind().name()));
        return d;
    }
    walk(&a.to_json(), &b.to_json(), "", abs, rel, &mut d);
    d
}

fn walk(a: &Value, b: &Value, path: &str, abs: f64, rel: f64, d: &mut Diff) {
    if d.structural.is_some() {
        return;
    }
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap_or(f64::NAN), y.as_f64().unwrap_or(f64::NAN));
            d.values += 1;
            if x != y {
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
