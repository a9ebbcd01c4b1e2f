//! The SVBRDF SG tables of the presets' params, shipped with the binary.
//!
//! The table depends on the BRDF model and the fit's params alone, never on
//! a scene (the stage has no inputs), so the tables for the lobe counts the
//! presets use (M = 2 for `draft`, 4 for the others) on the default grid
//! are fitted once, stored here as ordinary artifact files
//! (`table_m2.avis`, `table_m4.avis`: `avis export` and `avis inspect`
//! read them) and decoded at the first lookup, the way a real-time
//! renderer ships its BRDF tables. A fresh fit of M = 4 is 2.2–2.8 s of
//! every cold render on the 2-core machine; other params are fitted as
//! before. `embedded_tables_are_a_fresh_fit` checks every bit against a
//! fresh fit and rewrites the files when run with `AVIS_WRITE_TABLES=1`
//! (after a change to the fit).

use super::BrdfFitParams;
use super::fit::fit_table;
use avis_pipeline::artifact::BrdfSgTable;
use avis_pipeline::codec::decode_as;
use std::borrow::Cow;
use std::sync::OnceLock;

/// The lobe counts M whose default-grid tables ship.
pub const EMBEDDED_LOBES: [u32; 2] = [2, 4];

const FILES: [&[u8]; 2] = [include_bytes!("table_m2.avis"), include_bytes!("table_m4.avis")];

/// The params an embedded table was fitted with: the default grid and M.
pub fn embedded_params(lobes: u32) -> BrdfFitParams {
    BrdfFitParams { lobes, ..Default::default() }
}

/// The shipped table for `p`, if one was fitted with exactly these params
/// (None too where the file does not decode, e.g. before it is written).
pub fn embedded(p: &BrdfFitParams) -> Option<&'static BrdfSgTable> {
    static TABLES: [OnceLock<Option<BrdfSgTable>>; 2] = [const { OnceLock::new() }; 2];
    let k = EMBEDDED_LOBES.iter().position(|&m| *p == embedded_params(m))?;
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
        for (k, &m) in EMBEDDED_LOBES.iter().enumerate() {
            let fresh = fit_table(&embedded_params(m));
            if std::env::var_os("AVIS_WRITE_TABLES").is_some() {
                let name = format!("src/svbrdf_sg_fit/table_m{m}.avis");
                let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(&name);
                let bytes = encode(&fresh.into_any(), &Provenance::source("svbrdf_sg_fit")).expect("encode");
                std::fs::write(&path, bytes).expect("write the table");
                println!("wrote {}", path.display());
                continue;
            }
            let shipped = decode_as::<BrdfSgTable>(FILES[k]).expect("the shipped table decodes");
            assert!(
                shipped == fresh,
                "src/svbrdf_sg_fit/table_m{m}.avis differs from a fresh fit: after a change to the fit, rerun this \
                 test with AVIS_WRITE_TABLES=1 and commit the files (unchanged fit code: this machine's libm rounds \
                 differently from the one that wrote them)"
            );
            assert!(std::ptr::eq(
                embedded(&embedded_params(m)).expect("embedded"),
                embedded(&embedded_params(m)).unwrap()
            ));
        }
        // Other params are fitted, not looked up.
        assert!(embedded(&BrdfFitParams { lobes: 3, ..Default::default() }).is_none());
        assert!(embedded(&BrdfFitParams { n_alpha: 8, ..Default::default() }).is_none());
    }
}
