// The GPU twin of `shading::cpu::Shader::shade`: one invocation per shading
// point and chunk of lighting lobes, the same three parts in the same order,
// in f32, each term's unshadowed and shadowed sums apart (the diffuse term,
// then one per BRDF lobe); the CPU sums a point's chunks and combines the
// terms (`shading::ratio::combine`).
//
// 1. Diffuse: Σ_l ρd/π μ_l H₁(λ_l, n·p_l) (H₁ from the light's row), a sharp light scaled by the
//    visibility at the edges near its axis (`visibility_at`).
// 2. Specular: Σ_m Σ_l s_m μ_l μ_m e^(log scale) H₀(λ_lm, n·p_lm) over the
//    lobe products, culled below e^(cull_log_scale), sharp ones shadowed the
//    same way.
// 3. Wide lobes: minus the k × k Gauss–Legendre integral (k = n less one per
//    split, at least 1) over each cell's
//    occluded part of L_wide(ω) (B_wide(ω) + ρd/π cos θ), L_wide read from
//    the frame's wide-light map, in one chunk only.
//
// H₀ and H₁ read the hemisphere tables of `sg::hemisphere` (the same f64
// ratios, stored as f32) with the same Catmull–Rom interpolation and the
// same closed-form fast path for lobes clear of the horizon. Mirrors of the
// Rust structs are in `shading/gpu.rs`.

struct Config {
    point_count: u32,
    light_count: u32,
    nodes: u32,
    // Lights per invocation: each invocation shades one point against one
    // chunk of the lights, so no invocation runs long.
    chunk: u32,
    lambda_split: f32,
    cull_log_scale: f32,
    chunks: u32,
    // The chunk that holds the first wide light: it integrates the wide
    // lobes over the cells (all of them, through the map) and counts the nodes.
    node_chunk: u32,
    // The wide-light cube map (`shading::lobes::WideLightMap`): N, whether any lobe is wide.
    map_size: u32,
    map_any: u32,
    // ε of the sharp-lookup budget (`shading::cpu::SharpBudget`).
    lookup_tolerance: f32,
    // Terms per point in `radiance`: 1 + the most BRDF lobes a point has.
    groups: u32,
    // Gauss–Legendre (node, weight) in .xy: the rules of 1 to 8 nodes, the
    // k-node one from k(k − 1)/2.
    rules: array<vec4<f32>, RULE_SLOTS>,
}

struct GpuPoint {
    n: vec4<f32>,     // shading normal; w = 1 when the point faces the viewer
    t: vec4<f32>,     // tangent of the cells' frame
    b: vec4<f32>,     // bitangent
    kd: vec4<f32>,    // ρd / π
    range: vec4<u32>, // first cell (in this batch), cell count, BRDF lobe count, first lobe
}

// A BRDF lobe: world axis, λ; RGB specular weight, μ. A light: world
// axis, λ; RGB amplitude (w unused).
struct GpuLobe {
    axis_lambda: vec4<f32>,
    rgb_mu: vec4<f32>,
}

struct GpuCell {
    bounds: vec4<f32>, // φ0, φ1, θ0, θ1
    line: vec4<f32>,   // kind (0 visible, 1 occluded, 2 line, 3 meridian), k or c, b, visible side (1/0)
}

@group(0) @binding(0) var<uniform> cfg: Config;
@group(0) @binding(1) var<storage, read> points: array<GpuPoint>;
@group(0) @binding(2) var<storage, read> lobes: array<GpuLobe>;
@group(0) @binding(3) var<storage, read> lights: array<GpuLobe>;
@group(0) @binding(4) var<storage, read> cells: array<GpuCell>;
// The flat table, then the cosine table, each N_LAMBDA × N_V, then each
// light's H₁ row (`light_cosine`).
@group(0) @binding(5) var<storage, read> tables: array<f32>;
// Per point and chunk, `groups` terms, each (unshadowed, shadowed) RGB.
@group(0) @binding(6) var<storage, read_write> radiance: array<vec4<f32>>;
// Per point and chunk, two entries: (lobe pairs, culled pairs, sharp
// lookups, quadrature nodes), (skipped lookups, 0, 0, 0).
@group(0) @binding(7) var<storage, read_write> counts: array<vec4<u32>>;
// The wide-light map's RGB texels, row-major.
@group(0) @binding(8) var<storage, read> wide_map: array<vec4<f32>>;

// TAU, PI, HALF_PI, WORKGROUP_SIZE, EDGE_REACH_SIGMAS, SKIPPED_VISIBILITY,
// N_LAMBDA, N_V, LN_MIN, LN_MAX, LAMBDA_MIN, LAMBDA_MAX, ROW_ENTRIES,
// MAX_BRDF_LOBES, WIDE_BORDER, RULE_SLOTS, BASE_PHI: the prelude, made from
// their Rust sources (`shading::gpu::SOURCE`).

// e^x − 1 without cancellation for small |x|.
fn expm1(x: f32) -> f32 {
    if abs(x) < 1e-3 {
        return x * (1.0 + x * (0.5 + x / 6.0));
    }
    return exp(x) - 1.0;
}

// 2π (1 − e^(−2λ)) / λ.
fn sphere_integral(lambda: f32) -> f32 {
    if lambda < 1e-8 {
        return TAU * (2.0 - 2.0 * lambda);
    }
    return TAU * (-expm1(-2.0 * lambda) / lambda);
}

fn stretch(lambda: f32) -> f32 {
    return asinh(sqrt(lambda));
}

fn v_of_c(c: f32, k: f32) -> f32 {
    if k < 1e-6 {
        return c;
    }
    return asinh(c * sinh(k)) / k;
}

fn catmull_rom(p0: f32, p1: f32, p2: f32, p3: f32, f: f32) -> f32 {
    return p1 + 0.5 * f * (p2 - p0 + f * (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3 + f * (3.0 * (p1 - p2) + p3 - p0)));
}

fn raw(base: u32, i: u32, k: i32) -> f32 {
    // Ghost points past either end extrapolate linearly.
    if k < 0 {
        return 2.0 * tables[base + i * N_V] - tables[base + i * N_V + 1u];
    }
    if k >= i32(N_V) {
        return 2.0 * tables[base + i * N_V + N_V - 1u] - tables[base + i * N_V + N_V - 2u];
    }
    return tables[base + i * N_V + u32(k)];
}

// Row i of the table at `base` read at the stretched coordinate v (Catmull–Rom in v).
fn table_row(base: u32, i: u32, v: f32) -> f32 {
    let t = (v + 1.0) * 0.5 * f32(N_V - 1u);
    let j = min(u32(floor(t)), N_V - 2u);
    let f = t - f32(j);
    let ji = i32(j);
    return catmull_rom(raw(base, i, ji - 1), raw(base, i, ji), raw(base, i, ji + 1), raw(base, i, ji + 2), f);
}

fn row_ghost(base: u32, k: i32, v: f32) -> f32 {
    if k < 0 {
        return 2.0 * table_row(base, 0u, v) - table_row(base, 1u, v);
    }
    if k >= i32(N_LAMBDA) {
        return 2.0 * table_row(base, N_LAMBDA - 1u, v) - table_row(base, N_LAMBDA - 2u, v);
    }
    return table_row(base, u32(k), v);
}

// R(λ, c) of the table at `base` (0: flat, N_LAMBDA·N_V: cosine), as
// `sg::hemisphere`'s lookup: every row read at the query's own stretched
// coordinate v = asinh(c √λ) / asinh √λ, Catmull–Rom across rows in ln λ.
fn table_lookup(base: u32, lambda: f32, c: f32) -> f32 {
    let l = clamp(lambda, LAMBDA_MIN, LAMBDA_MAX);
    let t = (log(l) - LN_MIN) / (LN_MAX - LN_MIN) * f32(N_LAMBDA - 1u);
    let i = min(u32(floor(t)), N_LAMBDA - 2u);
    let f = clamp(t - f32(i), 0.0, 1.0);
    let ii = i32(i);
    let v = clamp(v_of_c(c, stretch(max(lambda, LAMBDA_MIN))), -1.0, 1.0);
    let r = catmull_rom(
        row_ghost(base, ii - 1, v),
        row_ghost(base, ii, v),
        row_ghost(base, ii + 1, v),
        row_ghost(base, ii + 2, v),
        f,
    );
    return clamp(r, 0.0, 1.0);
}

// e^(λ(√(1 − c²) − 1)) below e^(−16): the lobe does not reach the horizon
// (λ² c² > 32 λ − 256 for λ > 16, the root-free form of `shading::lobes`).
fn clear_of_horizon(lambda: f32, c: f32) -> bool {
    return lambda > 16.0 && lambda * lambda * min(c * c, 1.0) > 32.0 * lambda - 256.0;
}

// ∫ over the hemisphere of exp(λ (p·ω − 1)), c = n·p.
fn hemisphere_flat(lambda: f32, c: f32) -> f32 {
    if clear_of_horizon(lambda, c) {
        if c > 0.0 {
            return sphere_integral(lambda);
        }
        return 0.0;
    }
    return table_lookup(0u, lambda, clamp(c, -1.0, 1.0)) * sphere_integral(lambda);
}

// ∫ over the hemisphere of exp(λ (p·ω − 1)) (n·ω), c = n·p.
fn hemisphere_cosine(lambda: f32, c: f32) -> f32 {
    if clear_of_horizon(lambda, c) {
        if c <= 0.0 {
            return 0.0;
        }
        let e = exp(-2.0 * lambda);
        return c * TAU * ((1.0 + e) / lambda + expm1(-2.0 * lambda) / (lambda * lambda));
    }
    return table_lookup(N_LAMBDA * N_V, lambda, clamp(c, -1.0, 1.0)) * sphere_integral(lambda);
}

// H₁ of light l from its row (`sg::hemisphere::LambdaRow`), stored after
// the two tables: k, sinh k, the sphere integral, 0, then ROW_ENTRIES
// ratios over the light's stretched v, read linearly.
fn light_cosine(l: u32, lambda: f32, c: f32) -> f32 {
    if clear_of_horizon(lambda, c) {
        return hemisphere_cosine(lambda, c);
    }
    let base = 2u * N_LAMBDA * N_V + l * (4u + ROW_ENTRIES);
    let k = tables[base];
    let cc = clamp(c, -1.0, 1.0);
    var v = cc;
    if k >= 1e-6 {
        v = asinh(cc * tables[base + 1u]) / k;
    }
    let t = (clamp(v, -1.0, 1.0) + 1.0) * 0.5 * f32(ROW_ENTRIES - 1u);
    let j = min(u32(t), ROW_ENTRIES - 2u);
    let f = t - f32(j);
    let r0 = tables[base + 4u + j];
    let r1 = tables[base + 5u + j];
    return (r0 + (r1 - r0) * f) * tables[base + 2u];
}

// erfc by Numerical Recipes' Chebyshev fit (fractional error < 1.2e-7).
fn erfc(x: f32) -> f32 {
    let z = abs(x);
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t * exp(-z * z - 1.26551223 + t * (1.00002368 + t * (0.37409196 + t * (0.09678418 + t * (-0.18628806
        + t * (0.27886807 + t * (-1.13520398 + t * (1.48851587 + t * (-0.82215223 + t * 0.17087277)))))))));
    if x >= 0.0 {
        return r;
    }
    return 2.0 - r;
}

fn phi_cdf(x: f32) -> f32 {
    return 0.5 * erfc(-x * 0.7071067811865476);
}

// φ difference wrapped to (−π, π] (`cells::wrap`).
fn wrap_phi(d: f32) -> f32 {
    if d > PI {
        return d - TAU;
    }
    if d <= -PI {
        return d + TAU;
    }
    return d;
}

// Squared distance from the axis to a cell's box, local metric (`cells::box_distance2`).
fn box_distance2(c: GpuCell, phi: f32, theta: f32, s: f32) -> f32 {
    let a = wrap_phi(c.bounds.x - phi);
    let b = wrap_phi(c.bounds.y - phi);
    var dx = min(abs(a), abs(b));
    if a <= 0.0 && b >= 0.0 {
        dx = 0.0;
    }
    let dy = max(max(c.bounds.z - theta, theta - c.bounds.w), 0.0);
    return dx * s * dx * s + dy * dy;
}

// Squared distance from the axis to a cut cell's iso-line segment; -1 for
// none (`cells::segment_distance2`).
fn segment_distance2(c: GpuCell, phi: f32, theta: f32, s: f32) -> f32 {
    let kind = u32(c.line.x);
    var pa = vec2<f32>(0.0);
    var pb = vec2<f32>(0.0);
    if kind == 3u {
        let m = clamp(c.line.y, c.bounds.x, c.bounds.y);
        pa = vec2<f32>(m, c.bounds.z);
        pb = vec2<f32>(m, c.bounds.w);
    } else if kind == 2u {
        let k = c.line.y;
        let b = c.line.z;
        var lo = c.bounds.x;
        var hi = c.bounds.y;
        if abs(k) > 1e-12 {
            let x0 = (c.bounds.z - b) / k;
            let x1 = (c.bounds.w - b) / k;
            lo = max(lo, min(x0, x1));
            hi = min(hi, max(x0, x1));
        }
        if lo > hi {
            return -1.0;
        }
        pa = vec2<f32>(lo, clamp(k * lo + b, c.bounds.z, c.bounds.w));
        pb = vec2<f32>(hi, clamp(k * hi + b, c.bounds.z, c.bounds.w));
    } else {
        return -1.0;
    }
    let a = vec2<f32>(wrap_phi(pa.x - phi) * s, pa.y - theta);
    let e = vec2<f32>(wrap_phi(pb.x - phi) * s, pb.y - theta) - a;
    let len2 = dot(e, e);
    var u = 0.0;
    if len2 > 0.0 {
        u = clamp(-dot(a, e) / len2, 0.0, 1.0);
    }
    let q = a + u * e;
    return dot(q, q);
}

// Visible fraction of a sharp lobe whose axis is at (φ, θ): Φ(d√λ), d the
// signed distance to the nearest boundary within EDGE_REACH_SIGMAS σ
// (`cells::visibility_at`).
// `band` is the θ range of the point's cells (`cells::CellSet`): an axis
// farther than the reach from it sees no cell.
fn visibility_at(first: u32, count: u32, band: vec2<f32>, phi: f32, theta: f32, lambda: f32) -> f32 {
    let sqrt_l = sqrt(lambda);
    let reach_band = EDGE_REACH_SIGMAS / sqrt_l;
    if theta > HALF_PI || theta + reach_band <= band.x || theta - reach_band >= band.y {
        return 1.0;
    }
    let s = max(sin(theta), 1e-6);
    var occluded = false;
    for (var i = 0u; i < count; i = i + 1u) {
        let c = cells[first + i];
        if phi < c.bounds.x || phi >= c.bounds.y || theta < c.bounds.z || theta >= c.bounds.w {
            continue;
        }
        let kind = u32(c.line.x);
        if kind == 2u {
            let k = c.line.y;
            var d = (theta - k * phi - c.line.z) / sqrt(1.0 + (k / s) * (k / s));
            if c.line.w > 0.5 {
                d = -d;
            }
            return phi_cdf(d * sqrt_l);
        } else if kind == 3u {
            var d = (phi - c.line.y) * s;
            if c.line.w > 0.5 {
                d = -d;
            }
            return phi_cdf(d * sqrt_l);
        }
        occluded = kind == 1u;
        break;
    }
    let reach = EDGE_REACH_SIGMAS / sqrt_l;
    var nearest2 = reach * reach;
    for (var i = 0u; i < count; i = i + 1u) {
        let c = cells[first + i];
        let dy = max(max(c.bounds.z - theta, theta - c.bounds.w), 0.0);
        if dy * dy >= nearest2 {
            continue;
        }
        let kind = u32(c.line.x);
        if kind == 0u || (kind == 1u && occluded) {
            continue;
        }
        let db2 = box_distance2(c, phi, theta, s);
        if db2 >= nearest2 {
            continue;
        }
        var d2 = db2;
        if kind >= 2u {
            d2 = segment_distance2(c, phi, theta, s);
        }
        if d2 >= 0.0 {
            nearest2 = min(nearest2, d2);
        }
    }
    if nearest2 >= reach * reach {
        return select(1.0, 0.0, occluded);
    }
    let nearest = sqrt(nearest2);
    return phi_cdf(select(nearest, -nearest, occluded) * sqrt_l);
}

// (φ, θ) of a unit direction; θ by atan2, which keeps f32 accuracy near the
// pole where acos would lose half the digits (a sun's Φ(d√λ) would feel it).
fn angles(p: GpuPoint, w: vec3<f32>) -> vec2<f32> {
    let x = dot(w, p.t.xyz);
    let y = dot(w, p.b.xyz);
    var phi = atan2(y, x);
    if phi < 0.0 {
        phi = phi + TAU;
    }
    return vec2<f32>(phi, atan2(sqrt(x * x + y * y), dot(w, p.n.xyz)));
}

fn dir(p: GpuPoint, phi: f32, theta: f32) -> vec3<f32> {
    let st = sin(theta);
    return p.t.xyz * (st * cos(phi)) + p.b.xyz * (st * sin(phi)) + p.n.xyz * cos(theta);
}

// Catmull–Rom weights of the four texels around fraction f.
fn catmull_rom_weights(f: f32) -> vec4<f32> {
    let f2 = f * f;
    let f3 = f2 * f;
    return 0.5 * vec4<f32>(2.0 * f2 - f - f3, 2.0 - 5.0 * f2 + 3.0 * f3, f + 4.0 * f2 - 3.0 * f3, f3 - f2);
}

// The wide lighting at unit world direction `d`: Catmull–Rom in the cube
// map, as `WideLightMap::lookup` (face 2a + (d[a] < 0) of the largest
// component a, u = d[a+1]/|d[a]|, v = d[a+2]/|d[a]|, N × N texels plus a
// border of WIDE_BORDER).

fn wide_light(d: vec3<f32>) -> vec3<f32> {
    let ad = abs(d);
    var a = 2u;
    if ad.x >= ad.y && ad.x >= ad.z {
        a = 0u;
    } else if ad.y >= ad.z {
        a = 1u;
    }
    var face = 2u * a;
    if d[a] < 0.0 {
        face = face + 1u;
    }
    let inv = 1.0 / abs(d[a]);
    let n = cfg.map_size;
    let scale = f32(n) * 0.5;
    let x = (d[(a + 1u) % 3u] * inv + 1.0) * scale + f32(WIDE_BORDER) - 0.5;
    let y = (d[(a + 2u) % 3u] * inv + 1.0) * scale + f32(WIDE_BORDER) - 0.5;
    let side = n + 2u * WIDE_BORDER;
    let x0 = clamp(floor(x), 1.0, f32(n + 1u));
    let y0 = clamp(floor(y), 1.0, f32(n + 1u));
    let wx = catmull_rom_weights(x - x0);
    let wy = catmull_rom_weights(y - y0);
    let base = face * side * side + (u32(y0) - 1u) * side + (u32(x0) - 1u);
    var out = vec3<f32>(0.0);
    for (var j = 0u; j < 4u; j = j + 1u) {
        let row = base + j * side;
        let r = wide_map[row].xyz * wx.x + wide_map[row + 1u].xyz * wx.y + wide_map[row + 2u].xyz * wx.z
            + wide_map[row + 3u].xyz * wx.w;
        out = out + r * wy[j];
    }
    return out;
}

// A lighting × BRDF lobe product integrated over the hemisphere
// (`sg::product`, then H₀): its unshadowed weight h (of s μ_l), its axis and
// λ; culled when the product's scale is below e^(cull_log_scale).
struct Pair {
    h: f32,
    axis: vec3<f32>,
    lambda: f32,
    culled: bool,
}

fn pair(n: vec3<f32>, lobe: GpuLobe, li: GpuLobe) -> Pair {
    let p1 = li.axis_lambda.xyz;
    let lam1 = li.axis_lambda.w;
    let p2 = lobe.axis_lambda.xyz;
    let lam2 = lobe.axis_lambda.w;
    let v = p1 * lam1 + p2 * lam2;
    let lm = length(v);
    var axis = p1;
    if lm > 0.0 {
        axis = v / lm;
    }
    let denom = lm + lam1 + lam2;
    var log_scale = 0.0;
    if denom > 0.0 {
        let d = p1 - p2;
        log_scale = -lam1 * lam2 * dot(d, d) / denom;
    }
    if log_scale < cfg.cull_log_scale {
        return Pair(0.0, axis, lm, true);
    }
    return Pair(lobe.rgb_mu.w * exp(log_scale) * hemisphere_flat(lm, dot(n, axis)), axis, lm, false);
}

// The point's sharp-lookup threshold ε T / N over all its lights (every
// chunk computes it alike): T its unshadowed radiance summed over RGB, N
// its sharp terms (`shading::cpu::SharpBudget`); 0 when it has none.
fn lookup_threshold(p: GpuPoint) -> f32 {
    let n = p.n.xyz;
    var total = 0.0;
    var sharp = 0u;
    if any(p.kd.xyz > vec3<f32>(0.0)) {
        for (var l = 0u; l < cfg.light_count; l = l + 1u) {
            let li = lights[l];
            let lambda = li.axis_lambda.w;
            let h = light_cosine(l, lambda, dot(n, li.axis_lambda.xyz));
            let rgb = p.kd.xyz * li.rgb_mu.xyz * h;
            total = total + rgb.x + rgb.y + rgb.z;
            if lambda > cfg.lambda_split && h != 0.0 {
                sharp = sharp + 1u;
            }
        }
    }
    for (var m = 0u; m < p.range.z; m = m + 1u) {
        let lobe = lobes[p.range.w + m];
        for (var l = 0u; l < cfg.light_count; l = l + 1u) {
            let li = lights[l];
            let q = pair(n, lobe, li);
            if q.culled {
                continue;
            }
            let rgb = lobe.rgb_mu.xyz * li.rgb_mu.xyz * q.h;
            total = total + rgb.x + rgb.y + rgb.z;
            if (li.axis_lambda.w > cfg.lambda_split || lobe.axis_lambda.w > cfg.lambda_split) && q.h != 0.0 {
                sharp = sharp + 1u;
            }
        }
    }
    if sharp == 0u {
        return 0.0;
    }
    return cfg.lookup_tolerance * max(total, 0.0) / f32(sharp);
}

// Whether a sharp lobe at θ sees no cell: below the horizon, or farther
// than its reach above or below every cell (`CellSet::clear_of_cells`).
fn clear_of_cells(band: vec2<f32>, theta: f32, lambda: f32) -> bool {
    let reach = EDGE_REACH_SIGMAS / sqrt(lambda);
    return theta > HALF_PI || theta + reach <= band.x || theta - reach >= band.y;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn shade(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let idx = gid.x + gid.y * groups.x * WORKGROUP_SIZE;
    if idx >= cfg.point_count * cfg.chunks {
        return;
    }
    let p = points[idx / cfg.chunks];
    let ch = idx % cfg.chunks;
    let l0 = ch * cfg.chunk;
    let l1 = min(l0 + cfg.chunk, cfg.light_count);
    let base = idx * cfg.groups * 2u;
    if p.n.w < 0.5 {
        for (var g = 0u; g < 2u * cfg.groups; g = g + 1u) {
            radiance[base + g] = vec4<f32>(0.0);
        }
        counts[2u * idx] = vec4<u32>(0u);
        counts[2u * idx + 1u] = vec4<u32>(0u);
        return;
    }
    let n = p.n.xyz;
    let first = p.range.x;
    let count = p.range.y;
    let occluded = count > 0u;
    var band = vec2<f32>(1e9, -1e9);
    for (var i = 0u; i < count; i = i + 1u) {
        let b = cells[first + i].bounds;
        band = vec2<f32>(min(band.x, b.z), max(band.y, b.w));
    }
    var pairs = 0u;
    var culled = 0u;
    var sharp = 0u;
    var skipped = 0u;
    var nodes_used = 0u;
    var threshold = 0.0;
    if occluded && cfg.lookup_tolerance > 0.0 {
        threshold = lookup_threshold(p);
    }
    var du = vec3<f32>(0.0);
    var ds = vec3<f32>(0.0);
    var su: array<vec3<f32>, MAX_BRDF_LOBES>;
    var ss: array<vec3<f32>, MAX_BRDF_LOBES>;
    // Diffuse.
    if any(p.kd.xyz > vec3<f32>(0.0)) {
        for (var l = l0; l < l1; l = l + 1u) {
            let li = lights[l];
            let lambda = li.axis_lambda.w;
            let h = light_cosine(l, lambda, dot(n, li.axis_lambda.xyz));
            let rgb = p.kd.xyz * li.rgb_mu.xyz * h;
            var v = 1.0;
            if occluded && lambda > cfg.lambda_split && h != 0.0 {
                let a = angles(p, li.axis_lambda.xyz);
                if clear_of_cells(band, a.y, lambda) {
                    sharp = sharp + 1u;
                } else if threshold > 0.0 && dot(abs(rgb), vec3<f32>(1.0)) <= threshold {
                    v = SKIPPED_VISIBILITY;
                    skipped = skipped + 1u;
                } else {
                    v = visibility_at(first, count, band, a.x, a.y, lambda);
                    sharp = sharp + 1u;
                }
            }
            du = du + rgb;
            ds = ds + rgb * v;
        }
    }
    // Specular.
    for (var m = 0u; m < p.range.z; m = m + 1u) {
        let lobe = lobes[p.range.w + m];
        for (var l = l0; l < l1; l = l + 1u) {
            let li = lights[l];
            let q = pair(n, lobe, li);
            if q.culled {
                culled = culled + 1u;
                continue;
            }
            pairs = pairs + 1u;
            let rgb = lobe.rgb_mu.xyz * li.rgb_mu.xyz * q.h;
            var v = 1.0;
            if occluded && (li.axis_lambda.w > cfg.lambda_split || lobe.axis_lambda.w > cfg.lambda_split) && q.h != 0.0 {
                let a = angles(p, q.axis);
                if clear_of_cells(band, a.y, q.lambda) {
                    sharp = sharp + 1u;
                } else if threshold > 0.0 && dot(abs(rgb), vec3<f32>(1.0)) <= threshold {
                    v = SKIPPED_VISIBILITY;
                    skipped = skipped + 1u;
                } else {
                    v = visibility_at(first, count, band, a.x, a.y, q.lambda);
                    sharp = sharp + 1u;
                }
            }
            su[m] = su[m] + rgb;
            ss[m] = ss[m] + rgb * v;
        }
    }
    // Wide lobes over the occluded parts of the cells.
    if occluded && cfg.map_any == 1u && ch == cfg.node_chunk {
        {
            for (var i = 0u; i < count; i = i + 1u) {
                let c = cells[first + i];
                let kind = u32(c.line.x);
                if kind == 0u {
                    continue;
                }
                var pa = c.bounds.x;
                var pb = c.bounds.y;
                if kind == 3u {
                    let m = clamp(c.line.y, c.bounds.x, c.bounds.y);
                    if c.line.w > 0.5 {
                        pa = m;
                    } else {
                        pb = m;
                    }
                }
                let hp = 0.5 * (pb - pa);
                let mp = 0.5 * (pa + pb);
                if hp <= 0.0 {
                    continue;
                }
                // One node fewer per axis per split (`shading::cells::nodes_for`).
                let width = c.bounds.y - c.bounds.x;
                var splits = 0u;
                if width > 0.0 {
                    splits = u32(max(round(log2(TAU / f32(BASE_PHI) / width)), 0.0));
                }
                let k = max(select(0u, cfg.nodes - splits, cfg.nodes > splits), 1u);
                let off = k * (k - 1u) / 2u;
                for (var a = 0u; a < k; a = a + 1u) {
                    let phi = mp + hp * cfg.rules[off + a].x;
                    var ta = c.bounds.z;
                    var tb = c.bounds.w;
                    if kind == 2u {
                        let edge = clamp(c.line.y * phi + c.line.z, c.bounds.z, c.bounds.w);
                        if c.line.w > 0.5 {
                            ta = edge;
                        } else {
                            tb = edge;
                        }
                    }
                    let ht = 0.5 * (tb - ta);
                    let mt = 0.5 * (ta + tb);
                    if ht <= 0.0 {
                        continue;
                    }
                    let wp = cfg.rules[off + a].y * hp;
                    for (var b = 0u; b < k; b = b + 1u) {
                        let theta = mt + ht * cfg.rules[off + b].x;
                        nodes_used = nodes_used + 1u;
                        // L_wide(ω) (B_wide(ω) + ρd/π cos θ), each part from its term.
                        let wt = wp * cfg.rules[off + b].y * ht * sin(theta);
                        let w = dir(p, phi, theta);
                        let light = wide_light(w) * wt;
                        ds = ds - light * p.kd.xyz * cos(theta);
                        for (var m = 0u; m < p.range.z; m = m + 1u) {
                            let lobe = lobes[p.range.w + m];
                            if lobe.axis_lambda.w <= cfg.lambda_split {
                                let d = w - lobe.axis_lambda.xyz;
                                ss[m] = ss[m] - light * lobe.rgb_mu.xyz * (lobe.rgb_mu.w * exp(-0.5 * lobe.axis_lambda.w * dot(d, d)));
                            }
                        }
                    }
                }
            }
        }
    }
    // Unclamped: the chunks are summed, combined and clamped at 0 on the CPU.
    radiance[base] = vec4<f32>(du, 0.0);
    radiance[base + 1u] = vec4<f32>(ds, 0.0);
    for (var m = 0u; m + 1u < cfg.groups; m = m + 1u) {
        radiance[base + 2u + 2u * m] = vec4<f32>(su[m], 0.0);
        radiance[base + 3u + 2u * m] = vec4<f32>(ss[m], 0.0);
    }
    counts[2u * idx] = vec4<u32>(pairs, culled, sharp, nodes_used);
    counts[2u * idx + 1u] = vec4<u32>(skipped, 0u, 0u, 0u);
}
