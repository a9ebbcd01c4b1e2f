#!/usr/bin/env python3
"""Writes fixtures/gltf/morph_blob.gltf: a UV sphere (32 × 16) with two
morph targets (a stretch along +Y that lifts it off the floor, and a
squash that bulges it sideways), each with position and normal deltas,
and a looping 2 s clip "breathe" that animates their weights (LINEAR).
The buffer is embedded, so the file stands alone. Plain Python 3; the
output is deterministic (rerun: the same bytes)."""
import base64, json, math, struct, sys

NU, NV = 32, 16
pos, nrm = [], []
for j in range(NV + 1):
    th = math.pi * j / NV
    for i in range(NU + 1):
        ph = 2 * math.pi * i / NU
        n = (math.sin(th) * math.cos(ph), math.cos(th), math.sin(th) * math.sin(ph))
        nrm.append(n)
        pos.append(tuple(0.5 * c for c in n))
idx = []
for j in range(NV):
    for i in range(NU):
        a, b = j * (NU + 1) + i, (j + 1) * (NU + 1) + i
        idx += [a, a + 1, b, b, a + 1, b + 1]


def unit(v):
    l = math.sqrt(sum(c * c for c in v))
    return tuple(c / l for c in v)


# Target 0, stretch: (x, y, z) -> (0.8x, 1.5y + 0.25, 0.8z); target 1, squash: (1.3x, 0.6y - 0.2, 1.3z).
def target(sx, sy, dy):
    dp, dn = [], []
    for p, n in zip(pos, nrm):
        q = (sx * p[0], sy * p[1] + dy, sx * p[2])
        dp.append(tuple(a - b for a, b in zip(q, p)))
        m = unit((n[0] / sx, n[1] / sy, n[2] / sx))  # inverse transpose of the scale
        dn.append(tuple(a - b for a, b in zip(m, n)))
    return dp, dn


t0, t1 = target(0.8, 1.5, 0.25), target(1.3, 0.6, -0.2)
times = [0.0, 0.5, 1.0, 1.5, 2.0]
weights = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]

blob = b""
views, accessors = [], []


def add(data, fmt, count, typ, comp=5126, minmax=None):
    global blob
    while len(blob) % 4:
        blob += b"\0"
    views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
    blob += data
    a = {"bufferView": len(views) - 1, "componentType": comp, "count": count, "type": typ}
    if minmax:
        a["min"], a["max"] = minmax
    accessors.append(a)
    return len(accessors) - 1


def vec3(vs):
    return b"".join(struct.pack("<3f", *v) for v in vs)


def bounds(vs):
    return [min(v[k] for v in vs) for k in range(3)], [max(v[k] for v in vs) for k in range(3)]


P = add(vec3(pos), None, len(pos), "VEC3", minmax=bounds(pos))
N = add(vec3(nrm), None, len(nrm), "VEC3")
I = add(struct.pack(f"<{len(idx)}H", *idx), None, len(idx), "SCALAR", comp=5123)
T0P = add(vec3(t0[0]), None, len(pos), "VEC3", minmax=bounds(t0[0]))
T0N = add(vec3(t0[1]), None, len(pos), "VEC3")
T1P = add(vec3(t1[0]), None, len(pos), "VEC3", minmax=bounds(t1[0]))
T1N = add(vec3(t1[1]), None, len(pos), "VEC3")
TI = add(struct.pack(f"<{len(times)}f", *times), None, len(times), "SCALAR", minmax=([0.0], [2.0]))
W = add(struct.pack(f"<{len(weights)}f", *weights), None, len(weights), "SCALAR")
doc = {
    "asset": {"version": "2.0", "generator": "avis tools/make-morph-gltf.py"},
    "scene": 0,
    "scenes": [{"nodes": [0]}],
    "nodes": [{"name": "blob", "mesh": 0, "translation": [0.0, 0.5, 0.0]}],
    "meshes": [{"name": "blob", "weights": [0.0, 0.0], "primitives": [{
        "attributes": {"POSITION": P, "NORMAL": N}, "indices": I,
        "targets": [{"POSITION": T0P, "NORMAL": T0N}, {"POSITION": T1P, "NORMAL": T1N}]}]}],
    "animations": [{"name": "breathe", "samplers": [{"input": TI, "output": W, "interpolation": "LINEAR"}],
                    "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}]}],
    "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
    "bufferViews": views,
    "accessors": accessors,
}
out = sys.argv[1] if len(sys.argv) > 1 else "fixtures/gltf/morph_blob.gltf"
with open(out, "w") as f:
    json.dump(doc, f, indent=1)
    f.write("\n")
print(f"wrote {out}: {len(pos)} vertices, {len(idx) // 3} triangles, 2 morph targets, clip 'breathe' 2 s")
