"""`python -m solver escape`: the escape fraction and F_self (= 1 - escape fraction) of an emitter."""
from __future__ import annotations

import time

from ..solves.escape import ESCAPE_METHODS, compute_escape
from .common import (Console, Progress, add_common, add_tolerance, check_outputs, json_writer, load_emitter,
                     nonneg_int, positive_float, write_outputs)

NAME = "escape"


def add_parser(sub):
    esc = sub.add_parser("escape", help="escape fraction and self form factor of a lamp",
                         description="Fraction of the light leaving the lamp surface that escapes it.")
    add_common(esc, ESCAPE_METHODS, "hemicube")
    add_tolerance(esc)
    esc.add_argument("--patch-size", type=positive_float, metavar="METRES",
                     help="cut the emitter into patches no longer than this")
    esc.add_argument("--max-samples", type=nonneg_int, metavar="N", default=1000,
                     help="receivers on this many lamp patches picked at random with a fixed seed "
                          "(default 1000; the standard error is printed); 0 uses every patch")


def run(args, console: Console) -> int:
    check_outputs({"--json": args.json}, [args.emitter])
    emitter = load_emitter(args.emitter, args.unit, args.flip_normals, console)
    progress = Progress("escape", args.quiet)
    t0 = time.perf_counter()
    try:
        result = compute_escape(emitter, method=args.method, resolution=args.resolution,
                                patch_size_m=args.patch_size, max_samples=args.max_samples or None,
                                progress=progress, tolerance=args.tolerance)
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
           "error_estimate": getattr(result, "error_estimate", None),
           "decisions": getattr(result, "decisions", None),
           "inputs": {"emitter": str(args.emitter), "unit": args.unit, "patch_size_m": args.patch_size,
                      "max_samples": args.max_samples, "flip_normals": args.flip_normals,
                      "tolerance": args.tolerance, "requested_resolution": args.resolution}}
    if args.json:
        write_outputs({args.json: json_writer(doc)})
    se = f" +- {doc['standard_error']:.4f} (sampling, {doc['samples']} patches)" if doc["standard_error"] else ""
    print(f"escape fraction: {doc['escape_fraction']:.4f}{se}")
    print(f"F_self: {doc['self_form_factor']:.4f}")
    print(f"method: {method}" + (f", resolution {resolution}" if resolution else "") + f", {seconds:.2f} s")
    est = doc["error_estimate"] or {}
    if est.get("rms") is not None:
        print(f"estimated error of the escape fraction: {100 * est['rms']:.2g} % (resolution "
              f"{100 * est['resolution_part']:.2g} %, sampling {100 * est['sampling_part']:.2g} %)")
    return 0
