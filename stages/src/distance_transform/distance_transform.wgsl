// distance_transform.wgsl: the GPU twin of cpu.rs (same passes, same layout).
// Pass `rows`: one invocation per (map, row) computes the circular column
// distance to the nearest texel of each cls. Pass `texels`: one invocation
// per texel takes the minimum of angle-table entries over the rows.

struct DtConfig {
    n_phi: u32,
    n_theta: u32,
    map_count: u32,
    words_per_map: u32,
    table_stride: u32,
    d_max: f32,
    _pad0: u32,
    _pad1: u32,
}

// NONE, WORKGROUP_SIZE: the prelude (`distance_transform::gpu::SOURCE`).

@group(0) @binding(0) var<uniform> cfg: DtConfig;
@group(0) @binding(1) var<storage, read> bits: array<u32>;
@group(0) @binding(2) var<storage, read> table: array<f32>;
@group(0) @binding(3) var<storage, read_write> dist: array<u32>;
@group(0) @binding(4) var<storage, read_write> values: array<f32>;

fn bit(m: u32, t: u32) -> u32 {
    return (bits[m * cfg.words_per_map + t / 32u] >> (t % 32u)) & 1u;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn rows(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let id = gid.x + gid.y * nwg.x * WORKGROUP_SIZE;
    if (id >= cfg.map_count * cfg.n_theta) { return; }
    let m = id / cfg.n_theta;
    let k = id % cfg.n_theta;
    let n = cfg.n_phi;
    let base = (m * cfg.n_theta + k) * n * 2u;
    for (var cls = 0u; cls < 2u; cls++) {
        var first = NONE;
        for (var i = 0u; i < n; i++) {
            if (bit(m, k * n + i) == cls) { first = i; break; }
        }
        if (first == NONE) {
            for (var i = 0u; i < n; i++) { dist[base + 2u * i + cls] = NONE; }
            continue;
        }
        var last = first;
        for (var s = 1u; s <= n; s++) {
            let i = (first + s) % n;
            if (bit(m, k * n + i) == cls) { last = i; }
            dist[base + 2u * i + cls] = (i + n - last) % n;
        }
        var next = first;
        for (var s = 1u; s <= n; s++) {
            let i = (first + n - s) % n;
            if (bit(m, k * n + i) == cls) { next = i; }
            let d = (next + n - i) % n;
            dist[base + 2u * i + cls] = min(dist[base + 2u * i + cls], d);
        }
    }
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn texels(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let id = gid.x + gid.y * nwg.x * WORKGROUP_SIZE;
    let texels_per_map = cfg.n_phi * cfg.n_theta;
    if (id >= cfg.map_count * texels_per_map) { return; }
    let m = id / texels_per_map;
    let t = id % texels_per_map;
    let j = t / cfg.n_phi;
    let i = t % cfg.n_phi;
    let visible = bit(m, t);
    let opposite = 1u - visible;
    var best = cfg.d_max;
    for (var k = 0u; k < cfg.n_theta; k++) {
        let d = dist[((m * cfg.n_theta + k) * cfg.n_phi + i) * 2u + opposite];
        if (d != NONE) {
            best = min(best, table[(j * cfg.n_theta + k) * cfg.table_stride + d]);
        }
    }
    values[id] = select(-best, best, visible == 1u);
}
