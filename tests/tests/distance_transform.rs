//! The distance transform against an f64 brute force O((NφNθ)²), on the
//! maps where it is easiest to get wrong, and CPU/GPU bit identity.

use avis_pipeline::artifact::{MapLayout, Ssdf, VisibilityMaps};
use avis_stages::distance_transform::{DEFAULT_D_MAX, cpu, gpu};
use glam::DVec3;

/// Texel centre directions recomputed in f64 from ARCHITECTURE §3 note 4.
fn dir(l: &MapLayout, t: usize) -> DVec3 {
    let phi = ((t % l.n_phi as usize) as f64 + 0.5) * std::f64::consts::TAU / l.n_phi as f64;
    let theta = ((t / l.n_phi as usize) as f64 + 0.5) * l.theta_max as f64 / l.n_theta as f64;
    DVec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos())
}

/// Eq. 4 by brute force in f64, clamped.
fn brute(maps: &VisibilityMaps, d_max: f64) -> Vec<f64> {
    let l = maps.layout;
    let n = l.texels();
    let mut out = Vec::with_capacity(n * maps.map_count as usize);
    for m in 0..maps.map_count as usize {
        for v in 0..n {
            let vis = maps.visible(m, v);
            let mut best = d_max;
            for t in 0..n {
                if maps.visible(m, t) != vis {
                    let (a, b) = (dir(&l, v), dir(&l, t));
                    best = best.min(a.cross(b).length().atan2(a.dot(b)));
                }
            }
            out.push(if vis { best } else { -best });
        }
    }
    out
}

fn maps_from(layout: MapLayout, patterns: &[Box<dyn Fn(u32, u32) -> bool>]) -> VisibilityMaps {
    let mut maps = VisibilityMaps::new(layout, patterns.len() as u32);
    for (m, f) in patterns.iter().enumerate() {
        for j in 0..layout.n_theta {
            for i in 0..layout.n_phi {
                maps.set(m, (j * layout.n_phi + i) as usize, f(i, j));
            }
        }
    }
    maps
}

fn hard_maps(layout: MapLayout) -> VisibilityMaps {
    let (np, nt) = (layout.n_phi, layout.n_theta);
    let mut s = 0x2545_f491u32;
    let mut rnd = move || {
        s ^= s << 13;
        s ^= s >> 17;
        s ^= s << 5;
        s
    };
    let random: Vec<bool> = (0..np * nt * 3).map(|_| rnd() % 3 == 0).collect();
    let random2 = random.clone();
    let patterns: Vec<Box<dyn Fn(u32, u32) -> bool>> = vec![
        Box::new(|_, _| true),                               // all visible
        Box::new(|_, _| false),                              // all occluded
        Box::new(move |i, j| !(i == np / 3 && j == nt / 2)), // a single-texel hole
        Box::new(move |i, j| i == 5 && j == nt - 1),         // a single visible texel at the rim
        Box::new(move |i, _| i < 2 || i >= np - 2),          // a band across the φ = 0 seam
        Box::new(|_, j| j == 0),                             // only the polar row visible
        Box::new(move |i, j| j == 0 && i == 0),              // one texel at the pole
        Box::new(move |i, j| random[(j * np + i) as usize]),
        Box::new(move |i, j| random2[(np * nt + j * np + i) as usize] || j > nt / 2),
    ];
    maps_from(layout, &patterns)
}

fn layouts() -> Vec<MapLayout> {
    let theta_max = std::f32::consts::FRAC_PI_2 + 25f32.to_radians();
    vec![
        MapLayout { n_phi: 16, n_theta: 4, theta_max },
        MapLayout { n_phi: 32, n_theta: 8, theta_max },
        MapLayout { n_phi: 33, n_theta: 7, theta_max },
        MapLayout { n_phi: 64, n_theta: 16, theta_max },
    ]
}

#[test]
fn equals_brute_force() {
    for layout in layouts() {
        let maps = hard_maps(layout);
        let want = brute(&maps, DEFAULT_D_MAX as f64);
        let got = cpu::transform(&maps, DEFAULT_D_MAX);
        let worst = got.values.iter().zip(&want).map(|(a, b)| (*a as f64 - b).abs()).fold(0.0, f64::max);
        // f32 table entries: rounding of angles ≤ π is < 2e-7 rad.
        assert!(worst <= 1e-6, "{}×{}: max |Δ| = {worst:e}", layout.n_phi, layout.n_theta);
        // All-visible and all-occluded maps are ±D_max everywhere.
        let n = layout.texels();
        assert!(got.map(0).iter().all(|&d| d == DEFAULT_D_MAX));
        assert!(got.map(1).iter().all(|&d| d == -DEFAULT_D_MAX));
        assert_eq!(got.values.len(), n * maps.map_count as usize);
    }
}

#[test]
fn neighbouring_opposite_texels_straddle_zero() {
    // Two texels of opposite class side by side: ±the angle between their centres.
    let layout = MapLayout { n_phi: 32, n_theta: 8, theta_max: 2.0 };
    let maps = maps_from(layout, &[Box::new(|i, _| i < 16)]);
    let s: Ssdf = cpu::transform(&maps, DEFAULT_D_MAX);
    let (a, b) = (s.map(0)[3 * 32 + 15], s.map(0)[3 * 32 + 16]);
    assert!(a > 0.0 && b < 0.0 && (a + b).abs() < 1e-6, "{a} {b}");
}

#[test]
fn cpu_and_gpu_are_bit_identical() {
    let Some(gpu_ctx) = avis_pipeline::gpu::GpuContext::for_test("cpu_and_gpu_are_bit_identical") else {
        return;
    };
    for layout in layouts() {
        let maps = hard_maps(layout);
        let c = cpu::transform(&maps, DEFAULT_D_MAX);
        let g = gpu::transform(gpu_ctx, &maps, DEFAULT_D_MAX).unwrap();
        let differing = c.values.iter().zip(&g.values).filter(|(a, b)| a.to_bits() != b.to_bits()).count();
        assert_eq!(differing, 0, "{}×{} on {}", layout.n_phi, layout.n_theta, gpu_ctx.describe());
    }
    println!("bit-identical on {}", gpu_ctx.describe());
}

/// Pass 2 stops once the rows left are farther than the best distance at
/// Δφ = 0; the values are the scan of every row's, bit for bit: random
/// maps (blobs and noise) in each layout, D_max from π/32 to π.
#[test]
fn the_row_walk_stops_without_changing_a_bit() {
    use avis_stages::distance_transform::{DtConfig, angle_table};
    let mut u = avis_stages::random::uniforms(3);
    let mut compared = 0;
    for layout in layouts() {
        let (cx, cy, r, noise) = (u() * layout.n_phi as f64, u() * layout.n_theta as f64, 1.0 + 6.0 * u(), u() * 0.3);
        let blob: Box<dyn Fn(u32, u32) -> bool> = Box::new(move |i, j| {
            let (dx, dy) = (i as f64 - cx, j as f64 - cy);
            let h = ((i as u64).wrapping_mul(0x9E37_79B9) ^ (j as u64).wrapping_mul(0x85EB_CA6B)) % 1000;
            (dx * dx + dy * dy > r * r) ^ ((h as f64) < noise * 1000.0)
        });
        let maps = maps_from(layout, &[blob]);
        for d_max in [std::f32::consts::PI / 32.0, DEFAULT_D_MAX, 1.0, std::f32::consts::PI] {
            let got = cpu::transform(&maps, d_max);
            let c = DtConfig::new(&layout, maps.map_count, d_max);
            let table = angle_table(&layout);
            let (n, nt) = (layout.n_phi as usize, layout.n_theta as usize);
            for m in 0..maps.map_count as usize {
                let mut dist = vec![0u32; nt * n * 2];
                for k in 0..nt {
                    cpu::row_distances(&c, &maps.bits, m, k, &mut dist[k * n * 2..(k + 1) * n * 2]);
                }
                for j in 0..nt {
                    for i in 0..n {
                        let want = cpu::texel_value_scan(&c, &table, &maps.bits, &dist, m, j, i);
                        assert_eq!(
                            got.map(m)[j * n + i].to_bits(),
                            want.to_bits(),
                            "map {m} texel ({i}, {j}) D_max {d_max}"
                        );
                        compared += 1;
                    }
                }
            }
        }
    }
    assert!(compared > 1000, "{compared}");
}
