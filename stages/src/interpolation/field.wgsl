// The GPU twin of a shading point's field (`interpolation::blend::Field::d`)
// at every node of the cell grid (`interpolation::cells::Grid`): one
// invocation per (point, node). Each point blends up to four SSDF maps
// (or reads its own), each looked up bilinearly in the same world
// direction in that map's frame — periodic in φ, clamped in θ — exactly
// as `MapRef::lookup` does. Mirrors of the Rust structs are in
// `interpolation/gpu.rs`.

struct Config {
    point_count: u32,
    node_count: u32,
    n_phi: u32,
    n_theta: u32,
    theta_max: f32,
    texels: u32,
    _pad0: u32,
    _pad1: u32,
}

struct GpuPoint {
    t: vec4<f32>,
    b: vec4<f32>,
    n: vec4<f32>,
    range: vec4<u32>, // first entry, entry count
}

struct GpuFrame {
    t: vec4<f32>,
    b: vec4<f32>,
    n: vec4<f32>,
}

@group(0) @binding(0) var<uniform> cfg: Config;
@group(0) @binding(1) var<storage, read> points: array<GpuPoint>;
// (map index, weight bits).
@group(0) @binding(2) var<storage, read> entries: array<vec2<u32>>;
@group(0) @binding(3) var<storage, read> frames: array<GpuFrame>;
// Every map's texels, map after map.
@group(0) @binding(4) var<storage, read> values: array<f32>;
// (cos φ, sin φ, cos θ, sin θ) of each grid node, from the CPU's f32
// sin_cos, so the directions are the CPU's.
@group(0) @binding(5) var<storage, read> nodes: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> out: array<f32>;

// TAU, PI, HALF_PI, WORKGROUP_SIZE: the prelude (`interpolation::gpu::SOURCE`).

// atan(x) for |x| ≤ 1: one half-angle step (|h| ≤ tan π/8) and the series
// to h¹⁵ (truncation 2e-8). Vulkan allows atan 4096 ULP; the CPU twin's is
// correctly rounded, and a corner's D near zero must not change sign
// between them for the want of an accurate angle.
fn atan_unit(x: f32) -> f32 {
    let h = x / (1.0 + sqrt(1.0 + x * x));
    let h2 = h * h;
    var s = -1.0 / 15.0;
    s = 1.0 / 13.0 + h2 * s;
    s = -1.0 / 11.0 + h2 * s;
    s = 1.0 / 9.0 + h2 * s;
    s = -1.0 / 7.0 + h2 * s;
    s = 1.0 / 5.0 + h2 * s;
    s = -1.0 / 3.0 + h2 * s;
    s = 1.0 + h2 * s;
    return 2.0 * h * s;
}

fn atan2_precise(y: f32, x: f32) -> f32 {
    let ax = abs(x);
    let ay = abs(y);
    if ax == 0.0 && ay == 0.0 {
        return 0.0;
    }
    var a: f32;
    if ay <= ax {
        a = atan_unit(ay / ax);
    } else {
        a = HALF_PI - atan_unit(ax / ay);
    }
    if x < 0.0 {
        a = PI - a;
    }
    if y < 0.0 {
        a = -a;
    }
    return a;
}

fn lookup(m: u32, w: vec3<f32>) -> f32 {
    let f = frames[m];
    let x = dot(f.t.xyz, w);
    let y = dot(f.b.xyz, w);
    let z = dot(f.n.xyz, w);
    var phi = atan2_precise(y, x);
    if phi < 0.0 {
        phi = phi + TAU;
    }
    let theta = atan2_precise(sqrt(x * x + y * y), z);
    let np = cfg.n_phi;
    let nt = cfg.n_theta;
    let fx = phi / TAU * f32(np) - 0.5;
    let i0f = floor(fx);
    let ax = fx - i0f;
    let i0 = u32(((i32(i0f) % i32(np)) + i32(np)) % i32(np));
    let i1 = (i0 + 1u) % np;
    let fy = clamp(theta / cfg.theta_max * f32(nt) - 0.5, 0.0, f32(nt - 1u));
    var j0 = 0u;
    var ay = 0.0;
    if nt > 1u {
        j0 = min(u32(floor(fy)), nt - 2u);
        ay = fy - f32(j0);
    }
    let j1 = min(j0 + 1u, nt - 1u);
    let base = m * cfg.texels;
    let v00 = values[base + j0 * np + i0];
    let v10 = values[base + j0 * np + i1];
    let v01 = values[base + j1 * np + i0];
    let v11 = values[base + j1 * np + i1];
    let top = v00 + (v10 - v00) * ax;
    let bottom = v01 + (v11 - v01) * ax;
    return top + (bottom - top) * ay;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let idx = gid.x + gid.y * groups.x * WORKGROUP_SIZE;
    if idx >= cfg.point_count * cfg.node_count {
        return;
    }
    let p = points[idx / cfg.node_count];
    let node = nodes[idx % cfg.node_count];
    let st = node.w;
    let w = p.t.xyz * (st * node.x) + p.b.xyz * (st * node.y) + p.n.xyz * node.z;
    var total = 0.0;
    var sum = 0.0;
    for (var e = 0u; e < p.range.y; e = e + 1u) {
        let en = entries[p.range.x + e];
        let wt = bitcast<f32>(en.y);
        sum = sum + lookup(en.x, w) * wt;
        total = total + wt;
    }
    out[idx] = sum / total;
}
