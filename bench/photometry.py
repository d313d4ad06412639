"""Photometry benchmark: the full Type C table on the bundled lamps, its error against a finer run,
its flux against the escape computation, the far-field error against distance (the photometric
distance plot) and the far-field shortcut on a room grid.

    .venv/bin/python bench/photometry.py            # full run (about 10 min on an idle 2-core machine)
    .venv/bin/python bench/photometry.py --quick    # coarse smoke run, writes out/bench-photometry-quick/
    .venv/bin/python bench/photometry.py --auto-far-field [--sizes 30,100]
        # auto's far-field decision (solves/farfield.py) on room grids, against plain auto and a
        # focused-192 reference; writes OUT/photometry_far_field.json

Writes OUT/photometry_bench.json (every number) and OUT/photometry_distance.png; OUT is docs/ unless
--out is given. Every time is wall clock on one core (BLAS single-threaded), with the load average.
"""
from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).absolute().parent.parent
sys.path.insert(0, str(ROOT))

from solver import mesh_from_arrays  # noqa: E402
from solver.formats.meshio import read_mesh  # noqa: E402
from solver.solves.direct import compute_irradiance  # noqa: E402
from solver.solves.escape import compute_escape  # noqa: E402
from solver.solves.photometry import (compute_photometry, far_field_irradiance,  # noqa: E402
                                      photometric_distance)

FLUX = 1000.0
LAMPS = {"spiral_cfl": "blend_scenes/spiral_cfl.obj", "stick_3u": "blend_scenes/stick_3u.obj"}


def load():
    return os.getloadavg()[0]


def disk(radius=0.025, sides=64):
    ang = 2 * np.pi * np.arange(sides) / sides
    ring = np.stack([radius * np.cos(ang), -radius * np.sin(ang), np.zeros(sides)], 1)  # faces -z
    v = np.vstack([[0.0, 0.0, 0.0], ring])
    t = np.stack([np.zeros(sides, int), 1 + np.arange(sides), 1 + (np.arange(sides) + 1) % sides], 1)
    return mesh_from_arrays(v, t, name="disk")[0]


def table_runs(lamp, quick):
    steps = dict(c_step_deg=15.0, gamma_step_deg=7.5) if quick else dict(c_step_deg=5.0, gamma_step_deg=2.5)
    la = load()
    t = time.perf_counter()
    base = compute_photometry(lamp, flux_lm=FLUX, **steps)
    t_base = time.perf_counter() - t
    fine_res = 2 * base.resolution
    t = time.perf_counter()
    fine = compute_photometry(lamp, flux_lm=FLUX, resolution=fine_res, **steps)
    t_fine = time.perf_counter() - t
    diff = base.intensity_cd - fine.intensity_cd
    t = time.perf_counter()
    esc = compute_escape(lamp, max_samples=200 if quick else 1000)
    t_esc = time.perf_counter() - t
    return base, {
        "steps": steps, "resolution": base.resolution, "seconds": t_base, "load": la,
        "directions": base.decisions["directions_rendered"], "symmetry": base.symmetry,
        "efficiency": base.efficiency, "max_intensity_cd": base.max_intensity_cd,
        "max_direction_deg": base.max_direction_deg, "beam_angle_deg": base.beam_angle_deg,
        "fine_resolution": fine_res, "fine_seconds": t_fine, "fine_efficiency": fine.efficiency,
        "max_abs_error_rel_imax": float(np.abs(diff).max() / fine.max_intensity_cd),
        "rms_error_rel_imax": float(np.sqrt((diff ** 2).mean()) / fine.max_intensity_cd),
        "escape_fraction": esc.escape_fraction, "escape_standard_error": esc.standard_error,
        "escape_seconds": t_esc, "escape_samples": esc.samples}


def room(lamp, table, dist_m, quick):
    """Floor grid 1 m below the lamp's centre, 5 x 5 m: receivers 1 to 3.7 m from the lamp."""
    k = 12 if quick else 30
    x = np.linspace(-2.5, 2.5, k)
    xx, yy = np.meshgrid(x, x)
    pts = np.stack([xx.ravel(), yy.ravel(), np.full(k * k, -1.0)], 1) + np.asarray(table.photometric_centre)
    nrm = np.tile([0.0, 0.0, 1.0], (k * k, 1))
    la = load()
    t = time.perf_counter()
    near = compute_irradiance(lamp, pts, nrm, flux_lm=FLUX)
    t_near = time.perf_counter() - t
    t = time.perf_counter()
    far = far_field_irradiance(table, pts, nrm)
    t_far = time.perf_counter() - t
    # reference: the focused view at 4x auto's resolution (desk RMS 0.02-0.1 %, README)
    ref = compute_irradiance(lamp, pts, nrm, flux_lm=FLUX, method="focused", resolution=192).irradiance
    rel = far / ref - 1
    rel_auto = near.irradiance / ref - 1
    d = np.linalg.norm(pts - np.asarray(table.photometric_centre), axis=1)
    return {"receivers": int(k * k), "distance_range_m": [float(d.min()), float(d.max())],
            "photometric_distance_m": dist_m, "all_beyond_it": bool(dist_m is not None and d.min() >= dist_m),
            "near_method": near.method, "near_resolution": near.resolution, "reference": "focused 192",
            "near_seconds": t_near, "lookup_seconds": t_far, "load": la,
            "speed_up_lookup_only": t_near / max(t_far, 1e-9),
            "max_rel_error": float(np.abs(rel).max()), "rms_rel_error": float(np.sqrt((rel ** 2).mean())),
            "auto_max_rel_error": float(np.abs(rel_auto).max()),
            "auto_rms_rel_error": float(np.sqrt((rel_auto ** 2).mean()))}


def auto_far_field(sizes, out, tol=0.005, ref_sample=200):
    """Floor grids 1 m below the spiral (5 x 5 m: receivers 1.0-3.7 m away), k x k receivers:
    compute_irradiance (auto, tolerance) against compute_irradiance_far (auto's far-field decision;
    cold: the table not cached; warm: a second run, the table in memory), one process each, and
    both against focused 192 on ref_sample receivers spread over the grid."""
    from solver.solves import farfield
    lamp = read_mesh(ROOT / LAMPS["spiral_cfl"])
    centre = 0.5 * (lamp.vertices.min(0) + lamp.vertices.max(0))
    doc = {"command": f"bench/photometry.py --auto-far-field --sizes {','.join(map(str, sizes))}",
           "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "tolerance": tol, "grids": []}
    for k in sizes:
        x = np.linspace(-2.5, 2.5, k)
        xx, yy = np.meshgrid(x, x)
        pts = np.stack([xx.ravel(), yy.ravel(), np.full(k * k, -1.0)], 1) + centre
        nrm = np.tile([0.0, 0.0, 1.0], (k * k, 1))
        rec = {"receivers": k * k}
        la = load()
        t = time.perf_counter()
        plain = compute_irradiance(lamp, pts, nrm, flux_lm=FLUX, tolerance=tol)
        rec.update(plain_seconds=time.perf_counter() - t, plain_load=[la, load()],
                   plain_method=f"{plain.method} {plain.resolution}", plain_estimate=plain.error_estimate["rms"])
        for run in ("cold", "warm"):
            if run == "cold":
                farfield.clear_memory_cache()
            la = load()
            t = time.perf_counter()
            far = farfield.compute_irradiance_far(lamp, pts, nrm, flux_lm=FLUX, tolerance=tol)
            rec[f"far_{run}_seconds"] = time.perf_counter() - t
            rec[f"far_{run}_load"] = [la, load()]
            rec[f"far_{run}_decision"] = far.decisions["far_field"]
            rec[f"far_{run}_receivers"] = far.decisions["far_field_receivers"]
            rec[f"far_{run}_cost"] = far.decisions.get("far_field_cost")
        rec["far_estimate"] = far.error_estimate["rms"]
        sub = np.linspace(0, k * k - 1, min(ref_sample, k * k)).astype(int)
        ref = compute_irradiance(lamp, pts[sub], nrm[sub], flux_lm=FLUX, method="focused", resolution=192).irradiance
        served = np.isnan(far.form_factor[sub])
        for name, e in (("plain", plain.irradiance[sub]), ("far", far.irradiance[sub])):
            rel = e / ref - 1
            rec[f"{name}_rms"], rec[f"{name}_max"] = float(np.sqrt(np.mean(rel ** 2))), float(np.abs(rel).max())
        rel = far.irradiance[sub][served] / ref[served] - 1
        rec["served_in_reference_sample"] = int(served.sum())
        rec["served_rms"] = float(np.sqrt(np.mean(rel ** 2))) if served.any() else None
        rec["served_max"] = float(np.abs(rel).max()) if served.any() else None
        rec["speed_up_cold"] = rec["plain_seconds"] / rec["far_cold_seconds"]
        rec["speed_up_warm"] = rec["plain_seconds"] / rec["far_warm_seconds"]
        doc["grids"].append(rec)
        print(f"{k * k} receivers: plain {rec['plain_seconds']:.1f} s (load {rec['plain_load'][0]:.1f}), "
              f"far cold {rec['far_cold_seconds']:.1f} s / warm {rec['far_warm_seconds']:.1f} s "
              f"(load {rec['far_cold_load'][0]:.1f}), served {rec['far_cold_receivers']}; vs focused 192: "
              f"plain RMS {rec['plain_rms']:.3%} max {rec['plain_max']:.2%}, far RMS {rec['far_rms']:.3%} "
              f"max {rec['far_max']:.2%} (estimate {rec['far_estimate']}); {rec['far_cold_decision']}", flush=True)
        (out / "photometry_far_field.json").write_text(json.dumps(doc, indent=2, default=float) + "\n")
    print(f"wrote {out / 'photometry_far_field.json'}")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out")
    ap.add_argument("--auto-far-field", action="store_true", help="only auto's far-field decision on room grids")
    ap.add_argument("--sizes", default="30,100", help="grid sizes k (k x k receivers) for --auto-far-field")
    args = ap.parse_args(argv)
    out = Path(args.out or (ROOT / ("out/bench-photometry-quick" if args.quick else "docs")))
    out.mkdir(parents=True, exist_ok=True)
    if args.auto_far_field:
        return auto_far_field([int(s) for s in args.sizes.split(",")], out)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    doc = {"command": "bench/photometry.py" + (" --quick" if args.quick else ""), "commit": commit,
           "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "lamps": {}, "distance": {}}
    curves = {}
    for name, path in LAMPS.items():
        lamp = read_mesh(ROOT / path)
        table, rec = table_runs(lamp, args.quick)
        print(f"{name}: table {rec['directions']} directions, {rec['seconds']:.1f} s at resolution "
              f"{rec['resolution']} (load {rec['load']:.1f}); vs {rec['fine_resolution']}: max "
              f"{rec['max_abs_error_rel_imax']:.2%}, RMS {rec['rms_error_rel_imax']:.3%} of I_max; efficiency "
              f"{rec['efficiency']:.4f} (fine {rec['fine_efficiency']:.4f}), escape {rec['escape_fraction']:.4f}"
              f" +- {rec['escape_standard_error']:.4f}", flush=True)
        t = time.perf_counter()
        dist = photometric_distance(lamp, table, flux_lm=FLUX)
        rec["distance_seconds"] = time.perf_counter() - t
        rec["photometric_distance_m"] = dist.photometric_distance_m
        diameter = 2 * dist.distances_m[0] / 1.1
        curves[name] = (dist.distances_m / diameter, dist.max_error, dist.rms_error)
        doc["distance"][name] = {"diameter_m": diameter, "radii_m": dist.distances_m.tolist(),
                                 "max_error": dist.max_error.tolist(), "rms_error": dist.rms_error.tolist(),
                                 "near_method": dist.near_method, "near_resolution": dist.near_resolution}
        print(f"  photometric distance (1 %): {dist.photometric_distance_m} m = "
              f"{(dist.photometric_distance_m or float('nan')) / diameter:.2f} bounding diameters; "
              f"{rec['distance_seconds']:.1f} s", flush=True)
        rec["room"] = room(lamp, table, dist.photometric_distance_m, args.quick)
        r = rec["room"]
        print(f"  room grid {r['receivers']} receivers at {r['distance_range_m'][0]:.2f}-"
              f"{r['distance_range_m'][1]:.2f} m: near field ({r['near_method']} {r['near_resolution']}) "
              f"{r['near_seconds']:.2f} s, look-up {r['lookup_seconds'] * 1000:.1f} ms; against focused 192: "
              f"table max {r['max_rel_error']:.2%}, RMS {r['rms_rel_error']:.3%}; auto max "
              f"{r['auto_max_rel_error']:.2%}, RMS {r['auto_rms_rel_error']:.3%}", flush=True)
        doc["lamps"][name] = rec
    d = disk()
    t_disk = compute_photometry(d, flux_lm=FLUX)
    dd = photometric_distance(d, t_disk, flux_lm=FLUX)
    curves["disk (analytic)"] = (dd.distances_m / 0.05, dd.max_error, dd.rms_error)
    doc["distance"]["disk"] = {"diameter_m": 0.05, "photometric_distance_m": dd.photometric_distance_m,
                               "radii_m": dd.distances_m.tolist(), "max_error": dd.max_error.tolist()}
    print(f"disk D = 5 cm: photometric distance {dd.photometric_distance_m:.4f} m = "
          f"{dd.photometric_distance_m / 0.05:.2f} D (closed form on axis: 5 D)")
    (out / "photometry_bench.json").write_text(json.dumps(doc, indent=2, default=float) + "\n")
    plot(curves, out / "photometry_distance.png", doc)
    print(f"wrote {out / 'photometry_bench.json'} and {out / 'photometry_distance.png'}")


def plot(curves, path, doc):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for (name, (x, mx, rms)), col in zip(curves.items(), ("C0", "C1", "C2")):
        ax.loglog(x, 100 * np.maximum(mx, 1e-6), "-o", color=col, ms=3, label=f"{name}: max")
        ax.loglog(x, 100 * np.maximum(rms, 1e-6), ":", color=col, label=f"{name}: RMS")
    xs = np.geomspace(0.5, 40, 50)
    ax.loglog(xs, 100 / (4 * xs ** 2), "k--", lw=0.8, label="disk on axis, closed form 1/(4 (d/D)^2)")
    ax.axhline(1.0, color="grey", lw=0.8)
    ax.set_xlabel("distance from the photometric centre / bounding-sphere diameter D")
    ax.set_ylabel("|E_far / E_near - 1|  (%)")
    ax.set_title(f"far field (table, inverse square) against the near field, 64 points per sphere\n"
                 f"{doc['command']}, commit {doc['commit']}, {doc['date']}", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
