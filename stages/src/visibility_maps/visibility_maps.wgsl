// visibility_maps.wgsl: the GPU twin of cpu.rs. One invocation per
// (sample, 32-texel word): rotate each texel's local direction into the
// sample's frame, traverse the flat BVH with a stack, run the same
// watertight test as `crate::trace` (trace.rs), and write the word's bits.

// MAX_STACK, WORKGROUP_SIZE: the prelude (`visibility_maps::gpu::SOURCE`).

struct Config {
    sample_count: u32,
    texels: u32,
    words_per_map: u32,
    node_count: u32,
}

struct GpuNode {
    min: vec3<f32>,
    prim_count: u32,
    max: vec3<f32>,
    first_index: u32,
}

struct Frame {
    origin: vec4<f32>,
    t: vec4<f32>,
    b: vec4<f32>,
    n: vec4<f32>,
}

struct Tri {
    v0: vec4<f32>,
    v1: vec4<f32>,
    v2: vec4<f32>,
}

@group(0) @binding(0) var<uniform> cfg: Config;
@group(0) @binding(1) var<storage, read> nodes: array<GpuNode>;
@group(0) @binding(2) var<storage, read> tris: array<Tri>;
@group(0) @binding(3) var<storage, read> frames: array<Frame>;
@group(0) @binding(4) var<storage, read> dirs: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> bits: array<u32>;
// Per (sample, word): the texels to trace (all, for a full trace), and the
// visibility kept for the others (an incremental frame's plan).
@group(0) @binding(6) var<storage, read> trace_mask: array<u32>;
@group(0) @binding(7) var<storage, read> kept: array<u32>;

fn comp(v: vec3<f32>, k: u32) -> f32 {
    if (k == 0u) { return v.x; }
    if (k == 1u) { return v.y; }
    return v.z;
}

// Slab test with a relative pad, so the GPU's inexact 1/d only ever visits more boxes.
fn box_hit(n: GpuNode, o: vec3<f32>, inv: vec3<f32>) -> bool {
    let pad = 1e-5 * (abs(n.max - n.min) + abs(n.max) + abs(n.min)) + vec3<f32>(1e-30);
    let t0 = (n.min - pad - o) * inv;
    let t1 = (n.max + pad - o) * inv;
    let tmin = max(max(min(t0.x, t1.x), min(t0.y, t1.y)), max(min(t0.z, t1.z), 0.0));
    let tmax = min(min(max(t0.x, t1.x), max(t0.y, t1.y)), max(t0.z, t1.z));
    return tmin <= tmax;
}

fn tri_hit(o: vec3<f32>, kx: u32, ky: u32, kz: u32, s: vec3<f32>, tri: Tri) -> bool {
    let a = tri.v0.xyz - o;
    let b = tri.v1.xyz - o;
    let c = tri.v2.xyz - o;
    let ax = comp(a, kx) - s.x * comp(a, kz);
    let ay = comp(a, ky) - s.y * comp(a, kz);
    let bx = comp(b, kx) - s.x * comp(b, kz);
    let by = comp(b, ky) - s.y * comp(b, kz);
    let cx = comp(c, kx) - s.x * comp(c, kz);
    let cy = comp(c, ky) - s.y * comp(c, kz);
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    if ((u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0)) { return false; }
    let det = u + v + w;
    if (det == 0.0) { return false; }
    let t = u * (s.z * comp(a, kz)) + v * (s.z * comp(b, kz)) + w * (s.z * comp(c, kz));
    return (t > 0.0 && det > 0.0) || (t < 0.0 && det < 0.0);
}

fn occluded(o: vec3<f32>, d: vec3<f32>) -> bool {
    if (cfg.node_count == 0u) { return false; }
    let ad = abs(d);
    var kz = 2u;
    if (ad.x > ad.y) { if (ad.x > ad.z) { kz = 0u; } } else if (ad.y > ad.z) { kz = 1u; }
    var kx = (kz + 1u) % 3u;
    var ky = (kx + 1u) % 3u;
    if (comp(d, kz) < 0.0) { let tmp = kx; kx = ky; ky = tmp; }
    let s = vec3<f32>(comp(d, kx) / comp(d, kz), comp(d, ky) / comp(d, kz), 1.0 / comp(d, kz));
    let inv = vec3<f32>(1.0) / d;
    var stack: array<u32, MAX_STACK>;
    var sp = 0u;
    stack[0] = 0u;
    sp = 1u;
    loop {
        if (sp == 0u) { break; }
        sp -= 1u;
        let node = nodes[stack[sp]];
        if (!box_hit(node, o, inv)) { continue; }
        if (node.prim_count > 0u) {
            for (var p = node.first_index; p < node.first_index + node.prim_count; p++) {
                if (tri_hit(o, kx, ky, kz, s, tris[p])) { return true; }
            }
        } else if (sp + 2u <= 128u) {
            stack[sp] = node.first_index;
            stack[sp + 1u] = node.first_index + 1u;
            sp += 2u;
        }
    }
    return false;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let id = gid.x + gid.y * nwg.x * WORKGROUP_SIZE;
    if (id >= cfg.sample_count * cfg.words_per_map) { return; }
    let m = id / cfg.words_per_map;
    let w = id % cfg.words_per_map;
    let f = frames[m];
    let mask = trace_mask[id];
    var word = kept[id] & ~mask;
    for (var b = 0u; b < 32u; b++) {
        let t = w * 32u + b;
        if (t >= cfg.texels) { break; }
        if (((mask >> b) & 1u) == 0u) { continue; }
        let l = dirs[t];
        let d = f.t.xyz * l.x + f.b.xyz * l.y + f.n.xyz * l.z;
        if (!occluded(f.origin.xyz, d)) { word |= 1u << b; }
    }
    bits[id] = word;
}
