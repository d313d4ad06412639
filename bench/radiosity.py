"""Scene radiosity benchmark: accuracy against a converged reference, time, memory, scaling.

    .venv/bin/python bench/radiosity.py [--quick] [--sizes 1000,4000,16000] [--workers 2]

Case: blend_scenes/office (two spiral CFLs over a desk in a 4 x 3 x 2.8 m room, ceiling 0.7,
walls 0.5, floor 0.2), total illuminance on the 0.75 m workplane grid (192 points). Each run is a
`python -m solver scene` subprocess on a copy of office.toml with the patch size, exchange
resolution and direct method changed, so its wall time includes process start-up and its peak
memory is the child's maximum resident set size (ru_maxrss of the process and its workers).

Tables printed:
1. accuracy and time: RMS and max error of E on the grid against the reference run (finest
   patches, exchange hemicube 128, tolerance 1e-5) for a ladder of settings;
2. scaling: wall time and peak memory against the number of patches (room patch size chosen for
   about 1k / 4k / 16k patches), growth per doubling = (t2 / t1) ^ (1 / log2(n2 / n1)).
The machine's load average is printed next to each run.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OFFICE = ROOT / "blend_scenes" / "office"


def scene_text(patch_room: float, patch_desk: float, exchange: int, method: str, resolution: int,
               tolerance: float) -> str:
    t = (OFFICE / "office.toml").read_text()
    t = re.sub(r"patch_size = 0\.4\b", f"patch_size = {patch_room}", t)
    t = re.sub(r"patch_size = 0\.25\b", f"patch_size = {patch_desk}", t)
    t = t.replace('method = "auto"', f'method = "{method}"\nresolution = {resolution}\n'
                  f'exchange_resolution = {exchange}')
    t = t.replace("tolerance = 0.001", f"tolerance = {tolerance}")
    return t


def run(patch_room, patch_desk, exchange, method="auto", resolution=0, tolerance=1e-3, workers=2):
    with tempfile.TemporaryDirectory(dir=OFFICE) as tmp:  # inside office/: the mesh paths resolve
        f = Path(tmp) / "bench.toml"
        f.write_text(scene_text(patch_room, patch_desk, exchange, method, resolution, tolerance).replace(
            'mesh = "', 'mesh = "../').replace('points = "', 'points = "../'))
        out = Path(tmp) / "out"
        before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, "-m", "solver", "scene", str(f), "--out", str(out), "--quiet",
                            "--workers", str(workers)], cwd=ROOT, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if p.returncode != 0:
            raise RuntimeError(p.stderr)
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        doc = json.loads((out / "summary.json").read_text())
        grid = np.loadtxt(out / "Workplane.csv", delimiter=",", skiprows=1)
    return dict(e=grid[:, 6], e_ind=grid[:, 8], wall=wall, patches=doc["patches"], doc=doc,
                shooting=doc["decisions"].get("exchange", {}).get("shooting_patches", 0),
                peak_mb=max(peak, before) / 1024.0, load=load)


def err(e, ref):
    rel = (e - ref) / ref
    return 100 * float(np.sqrt((rel ** 2).mean())), 100 * float(np.abs(rel).max())


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="skip the reference ladder's finest runs")
    ap.add_argument("--sizes", default="1000,4000,16000")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--reference-patch", type=float, default=0.1)
    ap.add_argument("--scaling-only", action="store_true", help="only the time / memory table")
    a = ap.parse_args(argv)
    print(f"# bench/radiosity.py, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
          f"{os.cpu_count()} cores, workers {a.workers}")
    if not a.scaling_only:
        accuracy(a)
    scaling(a)


def accuracy(a):
    ref = run(a.reference_patch, 0.05, 128, "focused", 96, 1e-5, a.workers)
    print(f"reference: room patches {a.reference_patch} m, desk 0.05 m, exchange 128, focused 96, "
          f"tolerance 1e-5: {ref['patches']} patches, {ref['wall']:.1f} s (load {ref['load']:.1f}); "
          f"grid mean {ref['e'].mean():.2f} lux, indirect share {ref['e_ind'].mean() / ref['e'].mean():.3f}")
    print("\n| room patch | exchange | direct | patches | RMS % | max % | indirect RMS % | wall s | peak MB | load |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    ladder = [(0.5, 32, "auto", 0), (0.35, 64, "auto", 0), (0.25, 64, "auto", 0), (0.2, 64, "auto", 0)]
    if not a.quick:
        ladder += [(0.15, 64, "auto", 0), (0.2, 128, "auto", 0)]
    for patch, ex, meth, res in ladder:
        r = run(patch, 0.1, ex, meth, res, 1e-3, a.workers)
        rms, mx = err(r["e"], ref["e"])
        irms = 100 * float(np.sqrt((((r["e_ind"] - ref["e_ind"]) / ref["e"]) ** 2).mean()))
        print(f"| {patch} | {ex} | {meth} | {r['patches']} | {rms:.3f} | {mx:.3f} | {irms:.3f} | "
              f"{r['wall']:.1f} | {r['peak_mb']:.0f} | {r['load']:.1f} |", flush=True)


def scaling(a):
    print("\n| target patches | room patch m | patches (shooting) | wall s | peak MB | load | growth per doubling |")
    print("|---|---|---|---|---|---|---|")
    prev = None
    for n in [int(x) for x in a.sizes.split(",")]:
        # make_patches cuts each room triangle (hypotenuse about 5 m) into k^2 with k = 5 / h, and
        # the 12 room triangles dominate: n = 12 k^2 + desk and ballasts (about 800 at h >= 0.25)
        h = 5.0 / np.sqrt(max(n - 800, 200) / 12.0)
        r = run(round(h, 4), max(0.05, round(h, 4)), 64, "auto", 0, 1e-3, a.workers)
        g = ""
        if prev is not None:
            k = 1 / np.log2(r['shooting'] / prev['shooting'])
            g = f"{(r['wall'] / prev['wall']) ** k:.2f}x time, {(r['peak_mb'] / prev['peak_mb']) ** k:.2f}x memory"
        print(f"| {n} | {h:.3f} | {r['patches']} ({r['shooting']}) | {r['wall']:.1f} | {r['peak_mb']:.0f} | "
              f"{r['load']:.1f} | {g} |",
              flush=True)
        prev = r


if __name__ == "__main__":
    main()
