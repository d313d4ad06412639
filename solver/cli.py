"""Command line: `python -m solver irradiance ...` and `python -m solver escape ...`.

Exit codes: 0 success; 2 bad input (one line "error: ..." on stderr, no output file written);
130 interrupted (Ctrl-C), 143 terminated (SIGTERM), both without output; 1 internal error (with a
traceback: a bug to report).

irradiance: the receivers are a points CSV (x,y,z,nx,ny,nz) or a mesh (.obj / .ply), computed at
its patch centroids with patch normals (make_patches with --patch-size, else its triangles).
RESULT.csv has the header x,y,z,nx,ny,nz,E and one row per receiver in input (or patch) order;
E is in lux with --flux-lm, else W/m2. SUMMARY.json holds unit, min, mean, max, u0 (area-weighted
mean for meshes), flux_received (sum of E * patch area, lm or W, for meshes; null for points,
which have no area), receivers, emitter_area (m2), emitter_triangles, method, resolution,
seconds (wall clock of the computation), decisions (what "auto" chose and why; integer counts
summed over worker blocks) and the inputs. --exr bakes E into the receiver mesh's UV space.
--workers N splits the receivers into N contiguous blocks computed in a "spawn" process pool;
the solver's per-receiver results do not depend on the batching, so the output is identical to
--workers 1 (which runs in-process).

escape: prints the escape fraction and F_self (= 1 - escape fraction) of the emitter.

Checks made before any computation: input files, lengths and options; emitter normals (refused
when they point inward, unless --flip-normals); output paths (a missing output folder is created
when the results are written). Outputs are written only after the computation succeeded, all
through temporary files in the target folders, renamed at the end.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import multiprocessing as mp
import os
import queue as queue_mod
import re
import signal
import sys
import time
from pathlib import Path

import numpy as np

from . import escape as _esc
from . import irradiance as _irr
from .errors import Cancelled, SolverError
from .escape import compute_escape
from .irradiance import METHODS, compute_irradiance
from .lightmap import bake_lightmap
from .mesh import Mesh, make_patches, orientation
from .meshio import UNITS, atomic_write, read_mesh_report, read_points_csv, result_csv_text
from .stats import integral, summary

RESOLUTION_RANGE = getattr(_irr, "RESOLUTION_RANGE", (8, 4096))
ESCAPE_METHODS = tuple(getattr(_esc, "ESCAPE_METHODS", METHODS))
MAX_EXR_SIDE = 16384
MAX_WORKERS = 256


class UsageError(Exception):
    """A command-line mistake found by argparse (reported like a SolverError)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of usage + message
        raise UsageError(message)


# ---------------------------------------------------------------------------------------------
# argument types


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text}")
    return value


def _resolution(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    lo, hi = RESOLUTION_RANGE
    if not lo <= value <= hi:
        raise argparse.ArgumentTypeError(f"{value} is outside the supported range {lo}..{hi}")
    return value


def _workers(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 1 <= value <= MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"must be in 1..{MAX_WORKERS}, got {value}")
    return value


def _nonneg_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _exr_size(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 1024x512, got {text!r}")
    w, h = int(m.group(1)), int(m.group(2))
    if not (1 <= w <= MAX_EXR_SIDE and 1 <= h <= MAX_EXR_SIDE):
        raise argparse.ArgumentTypeError(f"width and height must be in 1..{MAX_EXR_SIDE}, got {w}x{h}")
    return w, h


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m solver",
                     description="Illuminance from self-shadowing lamp meshes by form factors (hemilux).")
    sub = parser.add_subparsers(dest="command", metavar="{irradiance,escape}")

    def common(p, methods):
        p.add_argument("--emitter", required=True, metavar="LAMP.obj", help="emitting mesh (.obj or .ply)")
        p.add_argument("--method", choices=methods, metavar="METHOD",
                       help=f"form factor method: {', '.join(methods)}")
        p.add_argument("--resolution", type=_resolution, metavar="N",
                       help=f"hemicube / image resolution in pixels ({RESOLUTION_RANGE[0]}..{RESOLUTION_RANGE[1]})")
        p.add_argument("--unit", choices=tuple(UNITS), default="m",
                       help="length unit of the mesh and point files (default m)")
        p.add_argument("--flip-normals", action="store_true",
                       help="reverse the emitter's triangle winding (normals pointing inward)")
        p.add_argument("--quiet", action="store_true", help="no progress or information on stderr")
        p.add_argument("--json", metavar="SUMMARY.json", help="write a JSON summary")

    irr = sub.add_parser("irradiance", help="irradiance / illuminance on receivers",
                         description="Irradiance (W/m2) or illuminance (lux) on receiver points or mesh patches.")
    common(irr, METHODS)
    flux = irr.add_mutually_exclusive_group(required=True)
    flux.add_argument("--flux-lm", type=_positive_float, metavar="F", help="lamp flux in lumens (result in lux)")
    flux.add_argument("--flux-w", type=_positive_float, metavar="F", help="lamp flux in watts (result in W/m2)")
    flux.add_argument("--exitance-w-m2", type=_positive_float, metavar="M",
                      help="uniform emitter exitance in W/m2 (with 1, E is the form factor)")
    irr.add_argument("--receivers", required=True, metavar="POINTS.csv|MESH.obj|MESH.ply",
                     help="points CSV (x,y,z,nx,ny,nz) or a receiver mesh")
    irr.add_argument("--occluder", action="append", default=[], metavar="MESH.obj",
                     help="an opaque mesh that casts shadows (repeatable)")
    irr.add_argument("--patch-size", type=_positive_float, metavar="METRES",
                     help="cut a receiver mesh into patches no longer than this (default: its triangles)")
    irr.add_argument("--emitter-patch-size", type=_positive_float, metavar="METRES",
                     help="cut the emitter into patches no longer than this (default: its triangles)")
    irr.add_argument("--workers", type=_workers, default=os.cpu_count() or 1, metavar="N",
                     help="processes to split the receivers over (default: all cores)")
    irr.add_argument("--out", required=True, metavar="RESULT.csv", help="per-receiver result CSV")
    irr.add_argument("--exr", metavar="LIGHTMAP.exr", help="float lightmap in the receiver mesh's UV space")
    irr.add_argument("--exr-size", type=_exr_size, metavar="WxH", help="lightmap size, e.g. 1024x512")
    irr.add_argument("--exr-dilate", type=_nonneg_int, default=2, metavar="N",
                     help="texels of edge padding around UV charts (default 2)")
    irr.set_defaults(method="auto")

    esc = sub.add_parser("escape", help="escape fraction and self form factor of a lamp",
                         description="Fraction of the light leaving the lamp surface that escapes it.")
    common(esc, ESCAPE_METHODS)
    esc.add_argument("--patch-size", type=_positive_float, metavar="METRES",
                     help="cut the emitter into patches no longer than this")
    esc.add_argument("--max-samples", type=_nonneg_int, metavar="N", default=1000,
                     help="receivers on this many lamp patches picked at random with a fixed seed "
                          "(default 1000; the standard error is printed); 0 uses every patch")
    esc.set_defaults(method="hemicube")
    return parser


# ---------------------------------------------------------------------------------------------
# messages and progress


class Console:
    def __init__(self, quiet: bool):
        self.quiet = quiet

    def info(self, msg: str):
        if not self.quiet:
            print(msg, file=sys.stderr, flush=True)

    @staticmethod
    def warn(msg: str):
        print(f"warning: {msg}", file=sys.stderr, flush=True)


class Progress:
    """Progress on stderr for runs longer than `delay` seconds: one updating line on a terminal,
    otherwise a line at most every `interval` seconds."""

    def __init__(self, label: str, quiet: bool, delay: float = 1.0, interval: float = 1.0):
        self.label, self.quiet, self.delay, self.interval = label, quiet, delay, interval
        self.t0 = time.perf_counter()
        self.last = -1e9
        self.tty = sys.stderr.isatty()
        self.shown = False

    def __call__(self, done, total) -> bool:
        if self.quiet:
            return True
        now = time.perf_counter()
        elapsed = now - self.t0
        if elapsed < self.delay or (now - self.last < (0.1 if self.tty else self.interval) and done < total):
            return True
        self.last = now
        frac = done / total if total else 1.0
        eta = f", about {elapsed * (1 - frac) / frac:.0f} s left" if 0 < frac < 1 else ""
        text = f"{self.label}: {done}/{total} ({100 * frac:.0f} %), {elapsed:.0f} s{eta}"
        if self.tty:
            print("\r" + text.ljust(72), end="", file=sys.stderr, flush=True)
        else:
            print(text, file=sys.stderr, flush=True)
        self.shown = True
        return True

    def finish(self):
        if self.shown and self.tty:
            print(file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------------------------
# inputs


def _check_output(path, kind: str, inputs) -> Path:
    """Fail early (before computing) for an output that could not be written. A missing folder is
    fine: it is created when the results are written, after the computation succeeded."""
    p = Path(path)
    if p.is_dir():
        raise SolverError(f"{kind} {p}: is a folder")
    folder = p.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise SolverError(f"{kind} {p}: {str(folder)!r} is a file, not a folder")
    if not os.access(folder, os.W_OK):
        raise SolverError(f"{kind} {p}: folder {str(folder)!r} is not writable")
    for src in inputs:
        if Path(src).resolve() == p.resolve():
            raise SolverError(f"{kind} {p} would overwrite the input {src}")
    return p


def _check_outputs(outputs: dict, inputs) -> None:
    seen = {}
    for kind, path in outputs.items():
        if path is None:
            continue
        p = _check_output(path, kind, inputs)
        key = p.resolve()
        if key in seen:
            raise SolverError(f"{kind} and {seen[key]} are the same file {p}")
        seen[key] = kind


def _flipped(mesh: Mesh) -> Mesh:
    uv = None if mesh.uv is None else mesh.uv[:, ::-1].copy()
    return Mesh(mesh.vertices, mesh.triangles[:, ::-1].copy(), uv, mesh.name)


def load_emitter(path, unit: str, flip: bool, console: Console) -> Mesh:
    mesh, report = read_mesh_report(path, unit)
    if report.changed:
        console.warn(f"emitter {path}: {report}")
    if flip:
        mesh = _flipped(mesh)
    side = orientation(mesh)
    if side == "inward":
        if flip:
            raise SolverError(f"emitter normals point inward after --flip-normals ({path}); "
                              f"they were right before: drop --flip-normals")
        raise SolverError(f"emitter normals point inward ({path}); fix the mesh or pass --flip-normals")
    return mesh


def load_mesh(path, unit: str, what: str, console: Console) -> Mesh:
    mesh, report = read_mesh_report(path, unit)
    if report.changed:
        console.warn(f"{what} {path}: {report}")
    return mesh


# ---------------------------------------------------------------------------------------------
# parallel irradiance

_QUEUE = None


def _init_worker(q):
    global _QUEUE
    _QUEUE = q
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and terminates us


def _run_block(job):
    block, points, normals, kwargs = job

    def progress(done, total):
        if _QUEUE is not None:
            _QUEUE.put((block, done))
        return True

    return compute_irradiance(points=points, normals=normals, progress=progress, **kwargs)


def _merge_decisions(blocks: list) -> dict:
    """Decisions of several receiver blocks: integers (not bools) are counts over receivers and are
    summed, nested dicts merged, other equal values kept, other differing values listed per block."""
    if not blocks:
        return {}
    out = {}
    for key in dict.fromkeys(k for d in blocks for k in d):
        vals = [d.get(key) for d in blocks]
        if all(isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)) for v in vals):
            out[key] = int(sum(vals))
        elif all(isinstance(v, dict) for v in vals):
            out[key] = _merge_decisions(vals)
        elif all(_jsonable(v) == _jsonable(vals[0]) for v in vals):
            out[key] = vals[0]
        else:
            out[key] = {"per_block": vals}
    return out


def _merge_results(results: list):
    if len(results) == 1:
        return results[0]
    first = results[0]
    methods = sorted({r.method for r in results})
    resolutions = sorted({r.resolution for r in results}, key=lambda x: -1 if x is None else x)
    first.irradiance = np.concatenate([r.irradiance for r in results])
    first.form_factor = np.concatenate([r.form_factor for r in results])
    first.patch_irradiance_sum = np.sum([r.patch_irradiance_sum for r in results], axis=0)
    first.method = methods[0] if len(methods) == 1 else "+".join(methods)
    first.resolution = resolutions[0] if len(resolutions) == 1 else max(x for x in resolutions if x)
    first.decisions = _merge_decisions([r.decisions for r in results])
    first.seconds = float(sum(r.seconds for r in results))
    return first


def run_irradiance_blocks(emitter, points, normals, kwargs, workers: int, progress):
    """compute_irradiance over contiguous receiver blocks in a spawn pool (in-process for 1)."""
    total = len(points)
    n = max(1, min(int(workers), total))
    if n == 1:
        return compute_irradiance(emitter, points, normals, progress=progress, **kwargs)
    bounds = np.linspace(0, total, n + 1).round().astype(int)
    jobs = [(b, points[bounds[b]:bounds[b + 1]], normals[bounds[b]:bounds[b + 1]],
             dict(kwargs, emitter=emitter)) for b in range(n)]
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    done = [0] * n
    pool = ctx.Pool(n, initializer=_init_worker, initargs=(q,))
    try:
        pending = pool.map_async(_run_block, jobs, chunksize=1)
        while not pending.ready():
            try:
                block, d = q.get(timeout=0.1)
                done[block] = d
                progress(sum(done), total)
            except queue_mod.Empty:
                pass
        results = pending.get()
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()
    if sum(done) < total:
        progress(total, total)
    return _merge_results(results)


# ---------------------------------------------------------------------------------------------
# outputs


def _jsonable(value):
    """JSON-safe copy: numpy scalars and arrays to Python, non-finite floats to None."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)


def _decisions_text(decisions: dict) -> str:
    return "; ".join(f"{k}: {v}" for k, v in decisions.items())


def _write_outputs(files: dict) -> None:
    """files: {path: writer(tmp_path)}; all written to temporaries first, then all renamed.
    Missing output folders are created first."""
    for path in files:
        try:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SolverError(f"{path}: cannot create its folder ({exc.strerror or exc})") from None
    with contextlib.ExitStack() as stack:
        for path, writer in files.items():
            tmp = stack.enter_context(atomic_write(path))
            writer(tmp)


def _text_writer(text: str):
    def write(tmp):
        with open(tmp, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
    return write


# ---------------------------------------------------------------------------------------------
# commands


def cmd_irradiance(args, console: Console) -> int:
    if args.exr_size is not None and args.exr is None:
        raise SolverError("--exr-size needs --exr LIGHTMAP.exr")
    rec_suffix = Path(args.receivers).suffix.lower()
    if rec_suffix not in (".csv", ".obj", ".ply"):
        raise SolverError(f"receivers {args.receivers}: expected a points .csv or a .obj / .ply mesh")
    if args.exr is not None:
        if args.exr_size is None:
            raise SolverError("--exr needs --exr-size WxH (e.g. --exr-size 1024x512)")
        if rec_suffix == ".csv":
            raise SolverError("--exr needs a receiver mesh with UVs, not points")
        if Path(args.exr).suffix.lower() != ".exr":
            raise SolverError(f"--exr {args.exr}: the lightmap file name must end in .exr")
        from .exr import available_backends
        if not available_backends():
            raise SolverError("--exr: no EXR writer: install the OpenEXR module (pip install openexr)")
    inputs = [args.emitter, args.receivers, *args.occluder]
    _check_outputs({"--out": args.out, "--json": args.json, "--exr": args.exr}, inputs)

    emitter = load_emitter(args.emitter, args.unit, args.flip_normals, console)
    occluders = tuple(load_mesh(p, args.unit, "occluder", console) for p in args.occluder)
    areas = None
    patches = None
    if rec_suffix == ".csv":
        points, normals = read_points_csv(args.receivers, args.unit)
        if args.patch_size is not None:
            console.info("note: --patch-size applies to receiver meshes; ignored for points")
    else:
        rmesh = load_mesh(args.receivers, args.unit, "receivers", console)
        if args.exr is not None and rmesh.uv is None:
            raise SolverError(f"--exr: receiver mesh {args.receivers} has no UVs (every face needs "
                              f"texture coordinates)")
        patches = make_patches(rmesh, args.patch_size)
        points, normals, areas = patches.centroids, patches.normals, patches.areas
    kwargs = dict(flux_lm=args.flux_lm, flux_w=args.flux_w, exitance_w_m2=args.exitance_w_m2,
                  occluders=occluders, method=args.method, resolution=args.resolution,
                  emitter_patch_size_m=args.emitter_patch_size)
    console.info(f"emitter {args.emitter}: {len(emitter.triangles)} triangles; "
                 f"{len(points)} receivers; {min(args.workers, len(points))} worker(s)")

    progress = Progress("irradiance", args.quiet)
    t0 = time.perf_counter()
    try:
        result = run_irradiance_blocks(emitter, points, normals, kwargs, args.workers, progress)
    finally:
        progress.finish()
    seconds = time.perf_counter() - t0
    values = np.asarray(result.irradiance, dtype=np.float64)
    if not np.isfinite(values).all():
        raise RuntimeError("the solver returned non-finite irradiance")
    console.info(f"method: {result.method}"
                 + (f", resolution {result.resolution}" if result.resolution else "")
                 + (f" ({_decisions_text(result.decisions)})" if result.decisions else ""))

    stats = summary(values, areas)
    flux_unit = "lm" if result.unit == "lux" else "W"
    flux_received = None if areas is None else integral(values, areas)
    doc = {
        "command": "irradiance",
        "unit": result.unit,
        **stats,
        "flux_received": flux_received,
        "flux_received_unit": None if areas is None else flux_unit,
        "receivers": int(len(values)),
        "receiver_kind": "points" if areas is None else "mesh patches",
        "receiver_area": None if areas is None else float(np.sum(areas)),
        "emitter_area": float(result.emitter_area_m2),
        "emitter_triangles": int(result.emitter_triangles),
        "occluders": len(occluders),
        "method": result.method,
        "resolution": result.resolution,
        "seconds": seconds,
        "solver_seconds": float(result.seconds),
        "workers": int(max(1, min(args.workers, len(values)))),
        "decisions": result.decisions,
        "inputs": {"emitter": str(args.emitter), "receivers": str(args.receivers),
                   "occluders": [str(p) for p in args.occluder], "unit": args.unit,
                   "flux_lm": args.flux_lm, "flux_w": args.flux_w, "exitance_w_m2": args.exitance_w_m2,
                   "requested_method": args.method, "patch_size_m": args.patch_size,
                   "emitter_patch_size_m": args.emitter_patch_size, "flip_normals": args.flip_normals},
    }
    files = {args.out: _text_writer(result_csv_text(points, normals, values))}
    if args.json:
        files[args.json] = _text_writer(json.dumps(_jsonable(doc), indent=2, allow_nan=False) + "\n")
    if args.exr:
        from .exr import write_exr
        w, h = args.exr_size
        image = bake_lightmap(patches.uv, values, w, h, dilate=args.exr_dilate)
        attrs = {"hemilux:unit": result.unit, "hemilux:method": result.method,
                 "hemilux:resolution": int(result.resolution or 0),  # 0: no image (analytic), as the add-on
                 "hemilux:min": stats["min"], "hemilux:mean": stats["mean"], "hemilux:max": stats["max"],
                 "hemilux:u0": stats["u0"]}
        files[args.exr] = lambda tmp: write_exr(tmp, image, attrs)
    _write_outputs(files)

    if not args.json:
        label = "illuminance E [lux]" if result.unit == "lux" else "irradiance E [W/m2]"
        print(f"{label} on {len(values)} {doc['receiver_kind']}: min {stats['min']:.4g}  "
              f"mean {stats['mean']:.4g}  max {stats['max']:.4g}  U0 {stats['u0']:.3f}")
        if flux_received is not None:
            print(f"flux received: {flux_received:.4g} {flux_unit} on {doc['receiver_area']:.4g} m2")
        print(f"method: {result.method}" + (f", resolution {result.resolution}" if result.resolution else "")
              + f", {seconds:.2f} s")
    return 0


def cmd_escape(args, console: Console) -> int:
    _check_outputs({"--json": args.json}, [args.emitter])
    emitter = load_emitter(args.emitter, args.unit, args.flip_normals, console)
    progress = Progress("escape", args.quiet)
    t0 = time.perf_counter()
    try:
        result = compute_escape(emitter, method=args.method, resolution=args.resolution,
                                patch_size_m=args.patch_size, max_samples=args.max_samples or None,
                                progress=progress)
    finally:
        progress.finish()
    seconds = time.perf_counter() - t0
    method = getattr(result, "method", args.method)
    resolution = getattr(result, "resolution", args.resolution)
    area = getattr(result, "emitter_area_m2", None)
    doc = {"command": "escape", "escape_fraction": float(result.escape_fraction),
           "self_form_factor": float(result.self_form_factor),
           "standard_error": float(getattr(result, "standard_error", 0.0)),
           "samples": int(getattr(result, "samples", 0)),
           "emitter_area": None if area is None else float(area),
           "emitter_triangles": int(len(emitter.triangles)), "method": method, "resolution": resolution,
           "seconds": seconds, "solver_seconds": float(getattr(result, "seconds", seconds)),
           "inputs": {"emitter": str(args.emitter), "unit": args.unit, "patch_size_m": args.patch_size,
                      "max_samples": args.max_samples, "flip_normals": args.flip_normals}}
    if args.json:
        _write_outputs({args.json: _text_writer(json.dumps(_jsonable(doc), indent=2, allow_nan=False) + "\n")})
    se = f" +- {doc['standard_error']:.4f} (sampling, {doc['samples']} patches)" if doc["standard_error"] else ""
    print(f"escape fraction: {doc['escape_fraction']:.4f}{se}")
    print(f"F_self: {doc['self_form_factor']:.4f}")
    print(f"method: {method}" + (f", resolution {resolution}" if resolution else "") + f", {seconds:.2f} s")
    return 0


def _one_line(msg) -> str:
    return " ".join(str(msg).split()) or "unknown error"


class Terminated(BaseException):
    """SIGTERM arrived: unwind (terminating worker processes, deleting temporaries) and exit 143."""


def _on_sigterm(signum, frame):
    raise Terminated()


def main(argv=None) -> int:
    """Run the command line; returns the exit code. SIGTERM is handled (and the previous handler
    restored) when called from the main thread."""
    installed, previous = False, None
    with contextlib.suppress(ValueError):  # ValueError: not in the main thread (embedded use)
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
        installed = True
    try:
        return _main(argv)
    finally:
        if installed:  # None: the previous handler was not set from Python
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


def _main(argv) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            raise UsageError("choose a command: irradiance or escape (see --help)")
    except UsageError as exc:
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return 2
    console = Console(args.quiet)
    try:
        if args.command == "irradiance":
            return cmd_irradiance(args, console)
        return cmd_escape(args, console)
    except SolverError as exc:
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, Cancelled):
        print("error: interrupted; no output written", file=sys.stderr)
        return 130
    except Terminated:
        print("error: terminated; no output written", file=sys.stderr)
        return 143
