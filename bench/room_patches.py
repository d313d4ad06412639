"""The room of issue 22 without its grid points: what a Blender scene usually is. hemilux reports the
receivers' patches at the tolerance; this compares 256 of them with Mitsuba 3.

    .venv/bin/python bench/room_patches.py                        # hemilux at 0.01, 0.03, 0.05
    .venv/bin/python bench/room_patches.py --tolerances 0.05 --levels 1   # the exchange without levels
    DRJIT_LIBLLVM_PATH=... .venv/bin/python bench/room_patches.py --reference   # (re)write the reference (5 min)

Scene: blend_scenes/room/room.toml with its grid removed (bench/room.py describes it). The sample:
256 of the receivers' 9,444 patches, drawn by numpy's default_rng(1) without replacement (not the
solver's own sample of its pilot, which is default_rng(0) over the same patches).

Reference (bench/data/room_patch_reference.json): Mitsuba 3 (bench/peers.mitsuba_irradiance, as
bench/room.py's) at each sampled patch's centroid moved 0.1 mm along its normal, 262,144 direct and
1,048,576 indirect samples per point; it keeps the points, E and its standard errors.

Each row: the tolerance, wall seconds (solve_scene on `--workers` processes, the scene file's
settings with accuracy = the tolerance), the exchange's chosen level and its estimate
(decisions.exchange.levels), the scene's error_estimate rms, and the RMS, mean and max of
E / E_ref - 1 over the 256 patches; "less SE" removes the reference's own variance (its mean
squared relative standard error) from the mean square.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(HERE))

from room import ROOM, _Quiet, git_commit, load, peer_objects  # noqa: E402

REFERENCE = HERE / "data" / "room_patch_reference.json"
SAMPLE = 256


def _scene(tolerance):
    from solver.formats.scenefile import read_scene_file
    scene, settings, _ = read_scene_file(ROOM, _Quiet())
    scene.grids.clear()
    settings.accuracy = tolerance
    return scene, settings


def sample():
    """(indices into the receivers' patches in result order, centroids, normals) of the sample."""
    from solver.solves.radiosity.patches import patches_stage
    scene, settings = _scene(0.01)
    s = patches_stage(scene, settings)
    recv = [k for k, o in enumerate(s.objs) if o.role == "receiver"]
    ridx = np.nonzero(np.isin(s.pat.obj[:s.n_pat], recv))[0]
    pick = np.sort(np.random.default_rng(1).choice(len(ridx), SAMPLE, replace=False))
    return pick, s.pat.centroids[ridx[pick]], s.pat.normals[ridx[pick]]


def write_reference(spp_direct, spp_indirect, seed=7):
    from peers import mitsuba_irradiance
    pick, c, n = sample()
    l0, t0 = os.getloadavg(), time.perf_counter()
    r = mitsuba_irradiance(peer_objects(), c + 1e-4 * n, n, spp_direct=spp_direct, spp_indirect=spp_indirect,
                           seed=seed)
    doc = {"command": "bench/room_patches.py --reference", "method": "Mitsuba 3 (bench/peers.mitsuba_irradiance)",
           "spp_direct": spp_direct, "spp_indirect": spp_indirect, "seed": seed,
           "seconds": time.perf_counter() - t0, "load_before": list(l0), "load_after": list(os.getloadavg()),
           "git_commit": git_commit(), "pick": pick.tolist(), "points": c.tolist(), "normals": n.tolist(),
           "e": r.e.tolist(), "se": r.se.tolist(), "e_direct": r.e_direct.tolist(), "e_indirect": r.e_indirect.tolist()}
    REFERENCE.write_text(json.dumps(doc) + "\n")
    print(f"wrote {REFERENCE}: {doc['seconds']:.0f} s, standard error of E "
          f"{100 * float(np.sqrt(np.mean((r.se / r.e) ** 2))):.3f} % RMS")


def run(tolerance, workers, ref):
    from solver import solve_scene
    scene, settings = _scene(tolerance)
    t0 = time.perf_counter()
    r = solve_scene(scene, settings, workers=workers)
    wall = time.perf_counter() - t0
    e = np.concatenate([s.e for s in r.receivers])[np.asarray(ref["pick"])]
    e_ref, se = np.asarray(ref["e"]), np.asarray(ref["se"])
    q = e / e_ref - 1.0
    ms = float(np.mean(q ** 2))
    lv = r.decisions["exchange"]["levels"]
    return {"tolerance": tolerance, "seconds": wall, "chosen_factor": lv.get("chosen_factor"),
            "levels_estimate": lv.get("estimate"), "estimate_rms": r.error_estimate["rms"],
            "rms": np.sqrt(ms), "rms_less_se": np.sqrt(max(ms - float(np.mean((se / e_ref) ** 2)), 0.0)),
            "mean": float(q.mean()), "max": float(np.abs(q).max()), "plan": lv.get("plan")}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tolerances", default="0.01,0.03,0.05")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--levels", default="search", help="solver/solves/radiosity/levels.LEVEL: 'search' (the "
                    "default: the pilot without grid points), 1 off, another integer that level alone")
    ap.add_argument("--reference", action="store_true", help="write bench/data/room_patch_reference.json and stop")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = ap.parse_args(argv)
    if args.reference:
        write_reference(262144, 1048576)
        return
    from solver.solves.radiosity import levels
    levels.LEVEL = None if args.levels == "search" else int(args.levels)
    ref = json.loads(REFERENCE.read_text())
    print(f"room without its grid: {SAMPLE} sampled receivers' patches against {REFERENCE.relative_to(ROOT)} "
          f"({ref['spp_direct']} + {ref['spp_indirect']} samples); git {git_commit()}; levels {args.levels}")
    print("| tolerance | wall s | level | its estimate | error_estimate rms | RMS | RMS less SE | mean | max | load |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for tol in [float(t) for t in args.tolerances.split(",") if t]:
        row = run(tol, args.workers, ref)
        row["load_after"] = load()
        rows.append(row)
        est = row["levels_estimate"]
        print(f"| {tol:g} | {row['seconds']:.1f} | {row['chosen_factor']} | "
              f"{'-' if est is None else f'{100 * est:.2f} %'} | {100 * row['estimate_rms']:.2f} % | "
              f"{100 * row['rms']:.3f} % | {100 * row['rms_less_se']:.3f} % | {100 * row['mean']:+.3f} % | "
              f"{100 * row['max']:.2f} % | {row['load_after']} |", flush=True)
    if args.json:
        args.json.write_text(json.dumps({"git_commit": git_commit(), "levels": args.levels, "rows": rows}, indent=1)
                             + "\n")


if __name__ == "__main__":
    main()
