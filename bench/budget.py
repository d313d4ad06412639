"""The whole answer's error budget on the room (issue 22; docs/radiosity.md, step 6): what each share
costs and what it changes at the 104 workplane points, against the same solve with that share spent in
full. Accuracy figures only (the times are printed, but a run beside other jobs is not a timing).

    .venv/bin/python bench/budget.py                  # both parts, about 3 min on 2 cores
    .venv/bin/python bench/budget.py --part patches   # or --part levels

Part `levels`: the exchange's search (levels.LEVEL None) against the exchange on the reported patches
(LEVEL 1): the chosen level, its Richardson estimate (RMS and max, relative to E) and the true
difference of the grid's E between the two, which the estimate must cover.
Part `patches`: the receivers' patches' direct light at PATCH_ACCURACY_FACTOR = 1, 4, 10 x the accuracy
(the exchange at factor 4 in every run, so that only the patches change): the change of the grid's E
against factor 1 (RMS, max, relative to E), the patches' own direct estimate, and the part the scene's
estimate charges for it (error_estimate.patches_direct: PATCH_PROPAGATION x it x the indirect share),
which must cover the change; the ratio change / (indirect share x patches' estimate) is the propagation
factor that results.PATCH_PROPAGATION (0.1) bounds.
Scene: blend_scenes/room/room.toml at --tolerance (default 0.005), --workers (default 2).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
ROOM = ROOT / "blend_scenes" / "room" / "room.toml"


def solve(tolerance, workers, level, patch_factor=None):
    from solver import solve_scene
    from solver.formats.scenefile import read_scene_file
    from solver.solves.radiosity import direct, levels

    class _Quiet:
        def __getattr__(self, name):
            return lambda *a, **k: None
    scene, settings, _ = read_scene_file(ROOM, _Quiet())
    settings.accuracy = tolerance
    levels.LEVEL, old = level, direct.PATCH_ACCURACY_FACTOR
    if patch_factor is not None:
        direct.PATCH_ACCURACY_FACTOR = patch_factor
    try:
        t = time.perf_counter()
        r = solve_scene(scene, settings, workers=workers)
        return r, time.perf_counter() - t
    finally:
        levels.LEVEL, direct.PATCH_ACCURACY_FACTOR = None, old


def rel(a, b):
    d = a / b - 1.0
    return float(np.sqrt(np.mean(d ** 2))), float(np.abs(d).max())


def part_levels(tol, workers):
    fine, t_fine = solve(tol, workers, 1)
    r, t = solve(tol, workers, None)
    lv = r.decisions["exchange"]["levels"]
    true_rms, true_max = rel(r.grids[0].e, fine.grids[0].e)
    print(f"levels at tolerance {tol:g}: {lv.get('plan')}")
    for st in lv.get("steps", []):
        extra = (f", difference {100 * st['difference_rms']:.3f} %, estimate {100 * st['estimate']:.3f} % RMS / "
                 f"{100 * st['estimate_max']:.3f} % max") if "estimate" in st else ""
        print(f"  factor {st['factor']:2d}: effective patch {st['effective_patch_m']:.3f} m, "
              f"{st['shooting_patches']} shooting patches{extra}")
    print(f"  chosen factor {lv['chosen_factor']}: estimate {100 * lv['estimate']:.3f} % RMS, "
          f"{100 * lv['estimate_max']:.3f} % max; against the reported patches' exchange {100 * true_rms:.3f} % "
          f"RMS, {100 * true_max:.3f} % max; {t:.1f} s against {t_fine:.1f} s "
          f"(load {os.getloadavg()[0]:.2f})")


def part_patches(tol, workers):
    base, t0 = solve(tol, workers, 4, 1.0)
    print(f"patches at the accuracy ({tol:g}), exchange at factor 4: {t0:.1f} s")
    for f in (4.0, 10.0):
        r, t = solve(tol, workers, 4, f)
        p = r.decisions["emitters"]["Lamp"]["patches"]
        est = r.error_estimate["patches_direct"]
        share = r.error_estimate["indirect_share"]
        ch_rms, ch_max = rel(r.grids[0].e, base.grids[0].e)
        print(f"  patches at {f:g} x ({p['accuracy']:g}, {p['method']}; their estimate "
              f"{100 * p['error_estimate']['rms']:.3f} % RMS): the grid's E moved {100 * ch_rms:.4f} % RMS, "
              f"{100 * ch_max:.4f} % max; charged {100 * est['rms']:.4f} % RMS, {100 * est['max']:.4f} % max; "
              f"propagation factor {ch_rms / (share * p['error_estimate']['rms']):.3f}; {t:.1f} s "
              f"(load {os.getloadavg()[0]:.2f})")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--part", choices=("levels", "patches", "both"), default="both")
    ap.add_argument("--tolerance", type=float, default=0.005)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    if a.part in ("levels", "both"):
        part_levels(a.tolerance, a.workers)
    if a.part in ("patches", "both"):
        part_patches(a.tolerance, a.workers)


if __name__ == "__main__":
    main()
