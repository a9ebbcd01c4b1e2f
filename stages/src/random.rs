//! The hash behind every random choice in avis: splitmix64 (Steele et al.
//! 2014). Counter-based use (hash of seed, index, dimension) keeps results
//! independent of thread scheduling.

/// splitmix64 of `x`.
pub fn splitmix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// Uniform numbers in [0, 1) from splitmix64 chained from `seed` (the
/// tests' random cases: deterministic, the same stream on every machine).
pub fn uniforms(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s = splitmix64(s);
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}
