//! The SVBRDF SG tables of the presets' params, shipped with the binary.
//!
//! The table depends on the BRDF model and the fit's params alone, never on
//! a scene (the stage has no inputs), so the tables the presets use (M = 2
//! for `draft`, 4 for `default` on the 16 × 12 grid, 4 on 32 × 24 for
//! `high` and `ultra`) are fitted once, stored here as ordinary artifact
//! files (`table_m2.avis`, `table_m4.avis`, `table_m4_32x24.avis`: `avis
//! export` and `avis inspect` read them) and decoded at the first lookup,
//! the way a real-time renderer ships its BRDF tables: a fresh fit would
//! be seconds of every cold render (docs/fits.md measures it); other params are fitted as before. `embedded_tables_are_a_fresh_fit`
//! checks every bit against a fresh fit and rewrites the files when run
//! with `AVIS_WRITE_TABLES=1` (after a change to the fit).

use super::BrdfFitParams;
use super::fit::fit_table;
use avis_pipeline::artifact::BrdfSgTable;
use avis_pipeline::codec::decode_as;
use std::borrow::Cow;
use std::sync::OnceLock;

/// (M, entries in α, entries in θo) of the tables that ship.
pub const EMBEDDED: [(u32, u32, u32); 3] = [(2, 16, 12), (4, 16, 12), (4, 32, 24)];

const FILES: [&[u8]; 3] =
    [include_bytes!("table_m2.avis"), include_bytes!("table_m4.avis"), include_bytes!("table_m4_32x24.avis")];

/// The file name of the `k`-th shipped table (what the test writes).
#[cfg(test)]
fn file_name(k: usize) -> String {
    match EMBEDDED[k] {
        (m, 16, 12) => format!("table_m{m}.avis"),
        (m, a, t) => format!("table_m{m}_{a}x{t}.avis"),
    }
}

/// The params the `k`-th shipped table was fitted with.
pub fn embedded_params(k: usize) -> BrdfFitParams {
    let (lobes, n_alpha, n_theta) = EMBEDDED[k];
    BrdfFitParams { lobes, n_alpha, n_theta, ..Default::default() }
}

/// The shipped table for `p`, if one was fitted with exactly these params
/// (None too where the file does not decode, e.g. before it is written).
pub fn embedded(p: &BrdfFitParams) -> Option<&'static BrdfSgTable> {
    static TABLES: [OnceLock<Option<BrdfSgTable>>; 3] = [const { OnceLock::new() }; 3];
    let k = (0..EMBEDDED.len()).position(|k| *p == embedded_params(k))?;
    TABLES[k].get_or_init(|| decode_as::<BrdfSgTable>(FILES[k]).ok()).as_ref()
}

/// The table for `p`: the shipped one where there is one (true), else a fresh fit (false).
pub fn table_for(p: &BrdfFitParams) -> (Cow<'static, BrdfSgTable>, bool) {
    match embedded(p) {
        Some(t) => (Cow::Borrowed(t), true),
        None => (Cow::Owned(fit_table(p)), false),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use avis_pipeline::artifact::Artifact;
    use avis_pipeline::codec::{Provenance, encode};

    /// The shipped tables are what the fit makes now, bit for bit; with
    /// `AVIS_WRITE_TABLES=1` the test writes them instead. (The fit is
    /// deterministic whatever the thread count; a libm whose `exp` or `ln`
    /// rounds differently from this machine's could change last bits, and
    /// the message then says so.)
    #[test]
    fn embedded_tables_are_a_fresh_fit() {
        for k in 0..EMBEDDED.len() {
            let fresh = fit_table(&embedded_params(k));
            let name = format!("src/svbrdf_sg_fit/{}", file_name(k));
            if std::env::var_os("AVIS_WRITE_TABLES").is_some() {
                let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(&name);
                let bytes = encode(&fresh.into_any(), &Provenance::source("svbrdf_sg_fit")).expect("encode");
                std::fs::write(&path, bytes).expect("write the table");
                println!("wrote {}", path.display());
                continue;
            }
            let shipped = decode_as::<BrdfSgTable>(FILES[k]).expect("the shipped table decodes");
            assert!(
                shipped == fresh,
                "{name} differs from a fresh fit: after a change to the fit, rerun this test with \
                 AVIS_WRITE_TABLES=1 and commit the files (unchanged fit code: this machine's libm rounds \
                 differently from the one that wrote them)"
            );
            assert!(std::ptr::eq(
                embedded(&embedded_params(k)).expect("embedded"),
                embedded(&embedded_params(k)).unwrap()
            ));
        }
        // Other params are fitted, not looked up.
        assert!(embedded(&BrdfFitParams { lobes: 3, ..Default::default() }).is_none());
        assert!(embedded(&BrdfFitParams { n_alpha: 8, ..Default::default() }).is_none());
    }
}
