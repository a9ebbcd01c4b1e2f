#!/usr/bin/env python3
"""Render the corpus references that the accuracy tests read: fixtures/corpus/.

For each seed: `avis gen-scene` writes fixtures/corpus/NN/scene.toml (its
assets named in fixtures/, not copied), `avis export-mitsuba` exports it, and
Mitsuba 3 renders it as two independent halves of --spp paths per pixel each
(in passes of at most --pass-spp). ref.exr is the halves' mean; noise.exr is
half their difference, whose RMS over the reference's mean is the mean's own
noise (ARCHITECTURE §8's metric). manifest.json records every setting, each
scene's noise and Mitsuba's time.

A glint of a small bright light in a glossy object is a few pixels hundreds
of times the image's mean that hold nearly all of its noise. While a scene's
noise is above --target-noise, the --tile x --tile block holding the most
of it is rendered again (a film crop) at --refine-factor times the paths and
blended in by path count, at most --max-tiles blocks. --refine-only starts
from the committed ref.exr and noise.exr instead of rendering the image.

The sampler is `independent`: on a glint pixel `ldsampler`'s estimates stop
converging (four seeds' standard deviation 1.4 % at 4096 paths, still 0.6 %
at 2^20, their mean 0.7 % under independent's), where `independent`'s falls
as 1/sqrt(N) (1.3 % to 0.11 %).

Run it with the Python that has Mitsuba (tools/install-mitsuba.sh):
  ~/.cache/avis-mitsuba/venv/bin/python tools/corpus-references.py \
      --avis target/release/avis --seeds 0..24 --size 96x72 --spp 32768
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time


def seeds(text):
    a, sep, b = text.partition("..")
    if not sep:
        raise argparse.ArgumentTypeError(f"--seeds {text}: use FIRST..END (END excluded), e.g. 0..24")
    return range(int(a), int(b))


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--avis", default="target/release/avis", help="the avis binary")
    p.add_argument("--seeds", type=seeds, default=range(0, 24))
    p.add_argument("--size", default="96x72")
    p.add_argument("--spp", type=int, default=32768, help="paths per pixel of each half")
    p.add_argument("--pass-spp", type=int, default=16384, help="paths per pixel of one Mitsuba pass")
    p.add_argument("--out", default="fixtures/corpus")
    p.add_argument("--fixtures", default="fixtures", help="the folder holding the assets")
    p.add_argument("--target-noise", type=float, default=0.005)
    p.add_argument("--tile", type=int, default=8)
    p.add_argument("--refine-factor", type=int, default=16)
    p.add_argument("--max-tiles", type=int, default=4)
    p.add_argument("--refine-only", action="store_true")
    args = p.parse_args()
    if args.spp % args.pass_spp:
        sys.exit(f"--spp {args.spp} must be a multiple of --pass-spp {args.pass_spp}")

    import numpy as np
    import mitsuba as mi

    mi.set_variant("llvm_ad_rgb")
    out = pathlib.Path(args.out)
    manifest_path = out / "manifest.json"
    manifest = json.loads(manifest_path.read_text()) if manifest_path.exists() else {"scenes": {}}
    settings = manifest.setdefault("settings", {})
    if settings.get("size", args.size) != args.size:
        sys.exit(f"--size {args.size}: {manifest_path} holds {settings['size']} scenes (use another --out)")
    settings.update(
        {
            "renderer": f"Mitsuba {mi.MI_VERSION}",
            "variant": "llvm_ad_rgb",
            "sampler": "independent",
            "size": args.size,
            "what": "ref.exr = mean of two independent halves; noise.exr = half their difference",
        }
    )
    command = " ".join(["tools/corpus-references.py"] + sys.argv[1:])
    if command not in settings.setdefault("commands", []):
        settings["commands"].append(command)
    with tempfile.TemporaryDirectory(prefix="avis-corpus-") as work:
        for seed in args.seeds:
            name = f"{seed:02}"
            scene = out / name / "scene.toml"
            assets = os.path.relpath(args.fixtures, out / name)
            if not args.refine_only:
                subprocess.run(
                    [args.avis, "-q", "gen-scene", "--seed", str(seed), "--size", args.size, "--assets", assets, "-o", str(scene)],
                    check=True,
                )
            xml = pathlib.Path(work) / name / "scene.xml"
            subprocess.run([args.avis, "-q", "export-mitsuba", str(scene), "-o", str(xml)], check=True)
            start = time.monotonic()
            if args.refine_only:
                entry = manifest["scenes"][name]
                ref = np.array(mi.Bitmap(str(out / name / "ref.exr")), dtype=np.float64)
                diff = np.array(mi.Bitmap(str(out / name / "noise.exr")), dtype=np.float64)
                halves = [ref + diff, ref - diff]
                spp = entry["spp_per_half"]
            else:
                entry = {"seed": seed, "spp_per_half": args.spp, "mitsuba_seconds": 0.0, "refined": []}
                halves = render_halves(mi, np, xml.read_text(), xml, args.spp, args.pass_spp, 1)
                spp = args.spp
            entry.setdefault("refined", [])
            refine(mi, np, xml, halves, spp, args, entry["refined"])
            mean = (halves[0] + halves[1]) / 2
            diff = (halves[0] - halves[1]) / 2
            noise = float(np.sqrt(np.mean(diff**2)) / np.mean(mean))
            mi.Bitmap(mean.astype(np.float32)).write(str(out / name / "ref.exr"))
            mi.Bitmap(diff.astype(np.float32)).write(str(out / name / "noise.exr"))
            entry["noise_all_pixels"] = round(noise, 6)
            entry["mitsuba_seconds"] = round(entry.get("mitsuba_seconds", 0.0) + time.monotonic() - start, 1)
            entry["cores"] = os.cpu_count()
            manifest["scenes"][name] = entry
            manifest_path.write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
            print(f"{name}: noise of the mean {noise * 100:.3f} % ({len(entry['refined'])} blocks refined)", flush=True)


def render_halves(mi, np, xml_text, xml, spp, pass_spp, seed, crop=None):
    """Two independent renders of `spp` paths per pixel each (of the crop
    (x, y, w, h) where given), in passes of at most `pass_spp` paths over
    the whole image's worth of pixels."""
    if crop is not None:
        x, y, w, h = crop
        window = "".join(
            f'<integer name="{k}" value="{v}"/>'
            for k, v in [("crop_offset_x", x), ("crop_offset_y", y), ("crop_width", w), ("crop_height", h)]
        )
        xml_text = xml_text.replace('<rfilter type="box"/>', '<rfilter type="box"/>' + window, 1)
        xml = xml.with_name(f"crop_{x}_{y}.xml")
        xml.write_text(xml_text)
    loaded = mi.load_file(str(xml), sampler="independent")
    film = loaded.sensors()[0].film()
    full = film.size()[0] * film.size()[1]
    pixels = film.crop_size()[0] * film.crop_size()[1]
    per_pass = min(spp, pass_spp * max(1, full // pixels))
    passes = -(-spp // per_pass)
    halves = []
    for half in range(2):
        acc = None
        for k in range(passes):
            n = min(per_pass, spp - k * per_pass)
            img = np.array(mi.render(loaded, spp=n, seed=seed + half * passes + k), dtype=np.float64) * n
            acc = img if acc is None else acc + img
        halves.append(acc / spp)
    return halves


def refine(mi, np, xml, halves, spp, args, refined):
    """Re-renders the block holding the most noise while the noise is above
    the target (see the module's doc), blending each in by path count."""
    xml_text = xml.read_text()
    t = args.tile
    paths = np.full(halves[0].shape[:2], float(spp))
    for b in refined:
        paths[b["y"] : b["y"] + b["h"], b["x"] : b["x"] + b["w"]] += b["spp_per_half"]
    while len(refined) < args.max_tiles:
        mean = (halves[0] + halves[1]) / 2
        diff = (halves[0] - halves[1]) / 2
        if np.sqrt(np.mean(diff**2)) / np.mean(mean) <= args.target_noise:
            return
        energy = (diff**2).sum(axis=2)
        height, width = energy.shape
        blocks = [(energy[y : y + t, x : x + t].sum(), x, y) for y in range(0, height, t) for x in range(0, width, t)]
        _, x, y = max(blocks)
        w, h = min(t, width - x), min(t, height - y)
        more = spp * args.refine_factor
        seed = 1_000_000 * (len(refined) + 1)
        fresh = render_halves(mi, np, xml_text, xml, more, args.pass_spp, seed, (x, y, w, h))
        n = paths[y : y + h, x : x + w, None]
        for k in range(2):
            block = halves[k][y : y + h, x : x + w]
            halves[k][y : y + h, x : x + w] = (block * n + fresh[k] * more) / (n + more)
        paths[y : y + h, x : x + w] += more
        refined.append({"x": x, "y": y, "w": w, "h": h, "spp_per_half": more})
        print(f"  block ({x}, {y}) {w}x{h} at {more} spp", flush=True)

if __name__ == "__main__":
    main()
