//! The assets `avis gen-scene` writes beside a generated scene, compiled
//! into the binary so that it works from any directory (the fixture maps,
//! meshes and textures of [`avis_pipeline::scene::generate`]).

macro_rules! assets {
    ($($path:literal),* $(,)?) => {
        /// Every asset a generated scene can name, by its path relative to the assets folder.
        pub static FILES: &[(&str, &[u8])] = &[$(($path, include_bytes!(concat!("../../fixtures/", $path))),)*];
    };
}

assets!(
    "env/city.hdr",
    "env/park.hdr",
    "env/studio.hdr",
    "env/corpus/apartment_512x256_dwab.exr",
    "env/corpus/bridge_512x256_dwab.exr",
    "env/corpus/dawn_512x256_dwab.exr",
    "env/corpus/lab_512x256_dwab.exr",
    "env/corpus/lobby_512x256_dwab.exr",
    "env/corpus/night_512x256_dwab.exr",
    "env/corpus/sky_512x256_dwab.exr",
    "env/corpus/sunrise_512x256_dwab.exr",
    "env/corpus/workshop_512x256_dwab.exr",
    "conventions/meshes/sphere.obj",
    "meshes/box.obj",
    "meshes/bunny.obj",
    "meshes/teapot.obj",
    "meshes/suzanne.obj",
    "meshes/plane.obj",
    "meshes/plane_uv.obj",
    "textures/albedo_gradient.png",
    "textures/alpha_checker.png",
);

/// The bytes of asset `path`.
pub fn bytes(path: &str) -> Option<&'static [u8]> {
    FILES.iter().find(|(p, _)| *p == path).map(|(_, b)| *b)
}

#[cfg(test)]
mod tests {
    /// The assets compiled in are exactly those a generated scene can name
    /// (`include_bytes!` needs literal paths, so the list is written twice).
    #[test]
    fn every_generated_asset_is_embedded() {
        let mut embedded: Vec<&str> = super::FILES.iter().map(|(p, _)| *p).collect();
        let mut every = avis_pipeline::scene::generate::every_asset();
        embedded.sort_unstable();
        every.sort_unstable();
        assert_eq!(embedded, every);
    }
}
