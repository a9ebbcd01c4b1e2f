//! GPU textures of the views, cached by a key that names what they show
//! (node, variant, display settings), so a frame re-uploads nothing.

use std::collections::HashMap;

/// The cache.
#[derive(Default)]
pub struct Textures {
    map: HashMap<String, egui::TextureHandle>,
}

impl Textures {
    /// The texture for `key`, made by `make` (w, h, RGB bytes) on first use.
    pub fn get(
        &mut self,
        ctx: &egui::Context,
        key: &str,
        make: impl FnOnce() -> (usize, usize, Vec<u8>),
    ) -> &egui::TextureHandle {
        self.map.entry(key.to_string()).or_insert_with(|| {
            let (w, h, rgb) = make();
            ctx.load_texture(key, egui::ColorImage::from_rgb([w, h], &rgb), egui::TextureOptions::NEAREST)
        })
    }
}
