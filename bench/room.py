"""The room of issue 22 (blend_scenes/room/): hemilux's `scene` against a path-traced reference
and Mitsuba 3 at several sample counts, in one run.

    .venv/bin/python bench/room.py                        # the table (hemilux at 3 tolerances, Mitsuba at 4 counts)
    .venv/bin/python bench/room.py --tolerances 0.005 --spp 64,256   # a subset
    .venv/bin/python bench/room.py --tolerances 0.005 --spp "" --levels 1   # the exchange on the reported patches
    nice -n 15 .venv/bin/python bench/room.py --reference   # (re)write the reference (about 50 min loaded)

Scene: blend_scenes/room/room.toml (make_room.py): a 4 x 4 x 2.8 m room, the spiral CFL (1000 lm,
black), a table, reflectances 0.2 / 0.5 / 0.7 / 0.3, 0.2 m patches, 104 workplane points.

Reference (bench/data/room_reference.json): Mitsuba 3 (bench/peers.mitsuba_irradiance: emitter
sampling for E_direct, the path integrator over cosine rays for E_indirect, all bounces with
Russian roulette) with --ref-spp samples per point (direct, indirect); the file keeps E, E_direct,
E_indirect per point with their standard errors, the command, seconds, load and commit. Mitsuba's
calibration: bench/test_peers_smoke.py (closed forms). A Mitsuba run of the table below is
compared with the reference through a different seed.

The table, one row per run, runs alternated (hemilux, Mitsuba, hemilux, ...) so that a change
of the machine's load falls on both: RMS and mean of E / E_ref - 1 over the 104 points (for Mitsuba
also the RMS its own standard errors predict), wall seconds, and for hemilux the seconds per
stage from its progress events (solve_scene's progress(stage, done, total), the stream the
`scene` command prints as progress lines; each stage is charged the time up to its last event):
set-up (reading the scene file), far field, direct, lamp balance, form factors (the exchange's
rows), iterations (the shooting), final gather, bright gather, rest (the balance and results).
hemilux runs in this process through solver.solve_scene with the scene file's settings and
accuracy = the tolerance (what `python -m solver scene --tolerance T` does), `--workers`
processes (default 2, the command's default on this machine). Mitsuba uses drjit's thread pool
(all cores). The load average is printed before and after every run. --json writes the rows.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(HERE))

ROOM = ROOT / "blend_scenes" / "room" / "room.toml"
REFERENCE = HERE / "data" / "room_reference.json"
STAGES = ("set-up", "far field", "direct", "lamp balance", "form factors", "iterations", "final gather",
          "bright gather", "rest")


def load() -> str:
    return "/".join(f"{x:.2f}" for x in os.getloadavg())


def git_commit() -> str:
    return subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True).stdout.strip()


class _Quiet:
    quiet = True

    def info(self, *a):
        pass

    def warn(self, *a):
        pass


def grid_points(toml_path=ROOM):
    g = np.loadtxt(Path(toml_path).parent / "workplane.csv", delimiter=",", skiprows=1)
    return g[:, :3], g[:, 3:6]


def peer_objects(toml_path=ROOM):
    """The scene file as PeerObjects (every mesh an OBJ read by the independent reader of
    references/path_tracer.py; emitters with exitance flux / area, every object its reflectance)."""
    import tomllib
    from peers import PeerObject
    from references.path_tracer import read_obj
    cfg = tomllib.loads(Path(toml_path).read_text())
    out = []
    for o in cfg["object"]:
        c = read_obj(Path(toml_path).parent / o["mesh"])
        area = 0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1).sum()
        m = o["flux_lm"] / area if o["role"] == "emitter" else 0.0
        rho = float(o.get("reflectance", 0.0))
        out.append(PeerObject(c.reshape(-1, 3), np.arange(3 * len(c)).reshape(-1, 3), rho, m, o["name"]))
    return out


def run_hemilux(tolerance, workers=2, toml_path=ROOM):
    """One solve as `scene --tolerance`: (grid E, dict of seconds per stage, wall seconds, summary)."""
    from solver import solve_scene
    from solver.formats.scenefile import read_scene_file
    t0 = time.perf_counter()
    scene, settings, _ = read_scene_file(Path(toml_path), _Quiet())
    settings.accuracy = tolerance
    events = [("set-up", time.perf_counter())]

    def progress(stage, done, total):
        events.append(("iterations" if stage.startswith("iteration") else stage, time.perf_counter()))
        return True
    r = solve_scene(scene, settings, progress=progress, workers=workers)
    t_end = time.perf_counter()
    per = dict.fromkeys(STAGES, 0.0)
    prev = t0
    for stage, t in events:
        per[stage] = per.get(stage, 0.0) + t - prev
        prev = t
    per["rest"] += t_end - prev
    ex = r.decisions.get("exchange", {})
    summary = {"patches": r.patches, "shooting_patches": ex.get("shooting_patches"), "iterations": r.iterations,
               "balance_error": r.balance_error, "balance_standard_error": r.balance_standard_error,
               "emitted": r.emitted_flux, "error_estimate_rms": r.error_estimate.get("rms"),
               "indirect_share": r.error_estimate.get("indirect_share"),
               "indirect_estimate": r.error_estimate.get("indirect_estimate"),
               # the lamp's direct flux on the receivers' patches (centroid E x area): in this closed room
               # it should equal emitted x (1 - the lamp's self fraction) (bench/lamp_reflect.py: 0.4021)
               "direct_flux_on_receivers": float(sum((s.e_direct * s.areas).sum() for s in r.receivers)),
               "direct_method": r.decisions["emitters"]["Lamp"]["method"],
               "lamp": {k: v for k, v in r.decisions["emitters"]["Lamp"].items()
                        if k.startswith(("far_field", "emitter_lod", "exchange", "lamp_side"))},
               "exchange": {k: v for k, v in ex.items() if k != "bright_gather"}}
    g = r.grids[0]
    return g.e, g.e_direct, g.e_indirect, per, t_end - t0, summary


def run_mitsuba(spp_direct, spp_indirect, seed, toml_path=ROOM):
    from peers import mitsuba_irradiance
    p, n = grid_points(toml_path)
    t0 = time.perf_counter()
    objs = peer_objects(toml_path)
    r = mitsuba_irradiance(objs, p, n, spp_direct=spp_direct, spp_indirect=spp_indirect, seed=seed)
    return r, time.perf_counter() - t0


def write_reference(spp_direct, spp_indirect, seed, path=REFERENCE, argv=None):
    l0, commit = os.getloadavg(), git_commit()
    r, wall = run_mitsuba(spp_direct, spp_indirect, seed)
    rel = r.se / r.e
    doc = {"command": "bench/room.py " + " ".join(sys.argv[1:] if argv is None else argv),
           "method": "Mitsuba 3 (bench/peers.mitsuba_irradiance)", "spp_direct": spp_direct,
           "spp_indirect": spp_indirect, "seed": seed, "seconds": wall, "load_before": list(l0),
           "load_after": list(os.getloadavg()), "git_commit": commit, "info": r.info,
           "standard_error_rel": {"rms": float(np.sqrt(np.mean(rel ** 2))), "max": float(rel.max())},
           "e": r.e.tolist(), "e_direct": r.e_direct.tolist(), "e_indirect": r.e_indirect.tolist(),
           "se": r.se.tolist(), "se_direct": r.se_direct.tolist(), "se_indirect": r.se_indirect.tolist()}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {path}: {spp_direct} + {spp_indirect} samples per point, {wall:.0f} s, standard error of E "
          f"{100 * doc['standard_error_rel']['rms']:.3f} % RMS ({100 * rel.max():.3f} % max) over the points; "
          f"E_indirect {100 * float(np.mean(r.e_indirect / r.e)):.1f} % of E")


def errors(e, ref):
    d = e / ref - 1.0
    return 100 * float(np.sqrt(np.mean(d ** 2))), 100 * float(np.mean(d))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tolerances", default="0.005,0.02,0.05")
    ap.add_argument("--spp", default="4096,16384,65536,131072",
                    help="Mitsuba's indirect samples per point (paths), comma-separated; its direct samples are "
                         "--direct-ratio times as many")
    ap.add_argument("--direct-ratio", type=int, default=4,
                    help="Mitsuba's direct (emitter) samples per indirect path (4: about the best split for a "
                         "given time here: its direct samples cost about a tenth of a path, with similar variance)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--reference", action="store_true", help="write bench/data/room_reference.json and stop")
    ap.add_argument("--ref-spp", default="2097152,2097152", help="the reference's samples: direct,indirect")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    ap.add_argument("--levels", default="search", help="the exchange's levels (solver/solves/radiosity/levels.LEVEL): "
                    "'search' the budget's search (the solver's default), 1 off (the reported patches), another "
                    "integer that level alone")
    args = ap.parse_args(argv)
    from solver.solves.radiosity import levels
    levels.LEVEL = None if args.levels == "search" else int(args.levels)
    if args.reference:
        sd, si = (int(x) for x in args.ref_spp.split(","))
        write_reference(sd, si, seed=1, argv=argv)
        return
    ref = json.loads(REFERENCE.read_text())
    e_ref = np.asarray(ref["e"])
    print(f"room: {ROOM.relative_to(ROOT)}; reference {REFERENCE.relative_to(ROOT)} ({ref['method']}, "
          f"{ref['spp_direct']} + {ref['spp_indirect']} samples per point, standard error of E "
          f"{100 * ref['standard_error_rel']['rms']:.3f} % RMS); git {git_commit()}; load {load()} (1/5/15 min)")
    tols = [float(t) for t in args.tolerances.split(",") if t]
    spps = [int(s) for s in args.spp.split(",") if s]
    order = []
    for k in range(max(len(tols), len(spps))):
        order += [("hemilux", tols[k])] if k < len(tols) else []
        order += [("mitsuba", spps[k])] if k < len(spps) else []
    rows = []
    for kind, x in order:
        l0 = load()
        if kind == "hemilux":
            e, ed, ei, per, wall, summ = run_hemilux(x, args.workers)
            rms, mean = errors(e, e_ref)
            row = dict(run=f"hemilux --tolerance {x:g}", rms_pct=rms, mean_pct=mean, seconds=wall, stages=per,
                       summary=summ, e=e.tolist(), e_direct=ed.tolist(), e_indirect=ei.tolist())
        else:
            r, wall = run_mitsuba(args.direct_ratio * x, x, args.seed)
            rms, mean = errors(r.e, e_ref)
            pred = 100 * float(np.sqrt(np.mean((r.se / e_ref) ** 2)))
            row = dict(run=f"mitsuba {args.direct_ratio * x}+{x} spp", rms_pct=rms, mean_pct=mean, seconds=wall, predicted_rms_pct=pred,
                       info={k: v for k, v in r.info.items() if k.endswith("_s")}, e=r.e.tolist(),
                       e_direct=r.e_direct.tolist(), e_indirect=r.e_indirect.tolist())
        row["load_before"], row["load_after"] = l0, load()
        rows.append(row)
        print(f"  {row['run']:26s} RMS {rms:6.3f} %  mean {mean:+6.3f} %  {wall:7.1f} s  "
              f"(load {l0} -> {row['load_after']})", flush=True)
    print(f"\n{'run':26s} {'RMS %':>6s} {'mean %':>7s} {'s':>7s}  " + " ".join(f"{s[:12]:>12s}" for s in STAGES))
    for row in rows:
        st = row.get("stages")
        cells = " ".join(f"{st[s]:12.1f}" for s in STAGES) if st else \
            f"(predicted RMS from its standard errors {row['predicted_rms_pct']:.3f} %)"
        print(f"{row['run']:26s} {row['rms_pct']:6.3f} {row['mean_pct']:+7.3f} {row['seconds']:7.1f}  {cells}")
    for row in rows:
        if "summary" in row:
            sm = {k: v for k, v in row["summary"].items() if k not in ("lamp", "exchange")}
            print(f"{row['run']}: {json.dumps(sm, default=str)}")
            print(f"    far field: {row['summary']['lamp'].get('far_field')}; stand-ins: "
                  + json.dumps({k: {x: v[x] for x in ('rows_with_stand_in', 'rows_with_fine_mesh')}
                                for k, v in row['summary']['exchange'].get('stand_ins', {}).items()}))
    if args.json:
        args.json.write_text(json.dumps({"git": git_commit(), "rows": rows}, indent=1, default=str) + "\n")


if __name__ == "__main__":
    main()
