//! Turning HDR values and signed fields into displayable sRGB bytes.

/// The tone maps and the sRGB preview of the image writer: one definition,
/// so that the inspector shows what `avis render -o x.png` writes.
pub use avis_pipeline::image_out::{Tonemap, display};

/// A diverging ramp for a signed value in [−max, max]: blue (negative,
/// occluded) through near-white (0) to red (positive, visible).
pub fn diverging(v: f32, max: f32) -> [u8; 3] {
    let t = if max > 0.0 { (v / max).clamp(-1.0, 1.0) } else { 0.0 };
    let (a, b) =
        if t < 0.0 { ([0.95, 0.95, 0.95], [0.1, 0.25, 0.85]) } else { ([0.95, 0.95, 0.95], [0.85, 0.15, 0.1]) };
    let s = t.abs();
    std::array::from_fn(|c| (((1.0 - s) * a[c] + s * b[c]) * 255.0).round() as u8)
}

/// The colour of refinement level `l` (1-based) in sample views.
pub fn level_colour(l: u8) -> egui::Color32 {
    const C: [egui::Color32; 6] = [
        egui::Color32::from_rgb(80, 160, 255),
        egui::Color32::from_rgb(60, 220, 120),
        egui::Color32::from_rgb(255, 200, 40),
        egui::Color32::from_rgb(255, 90, 60),
        egui::Color32::from_rgb(220, 80, 255),
        egui::Color32::from_rgb(240, 240, 240),
    ];
    C[(l.max(1) as usize - 1).min(C.len() - 1)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tonemaps_are_monotone_and_bounded() {
        for t in Tonemap::ALL {
            let mut last = -1.0;
            for k in 0..200 {
                let y = t.apply(k as f32 * 0.05);
                assert!((0.0..=1.0).contains(&y) && y >= last, "{t:?}");
                last = y;
            }
            assert_eq!(t.apply(f32::NAN), 0.0);
        }
        assert_eq!(diverging(0.0, 1.0), [242, 242, 242]);
        assert!(diverging(-1.0, 1.0)[2] > 200 && diverging(1.0, 1.0)[0] > 200);
    }
}
