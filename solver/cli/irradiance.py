"""`python -m solver irradiance`: direct irradiance from one emitter on receiver points or mesh patches.

The receivers are a points CSV (x,y,z,nx,ny,nz) or a mesh (.obj / .ply), computed at its patch
centroids with patch normals (make_patches with --patch-size, else its triangles). RESULT.csv has
the header x,y,z,nx,ny,nz,E and one row per receiver in input (or patch) order; E is in lux with
--flux-lm, else W/m2. SUMMARY.json holds unit, min, mean, max, u0 (area-weighted mean for meshes),
flux_received (sum of E * patch area, lm or W, for meshes; null for points, which have no area),
receivers, emitter_area (m2), emitter_triangles, method, resolution, seconds (wall clock of the
computation), decisions (what "auto" chose and why; integer counts summed over worker blocks;
far_field and far_field_receivers: whether the lamp's own intensity table served the far receivers,
solves/farfield.py) and the inputs. --exr bakes E into the receiver mesh's UV space. --png OUT.png
draws the plan view of a receiver mesh (OUT-facing+x.png ... per facing direction when it has no
single view) or the value chart of receiver points (report/pictures.py), --png-size PX long. --workers N splits the receivers into
N contiguous blocks computed in a "spawn" process pool (api.irradiance_steps), identical to --workers 1.
"""
from __future__ import annotations

from pathlib import Path

from .. import api
from ..core.errors import SolverError
from ..formats.exr import available_backends
from ..formats.meshio import read_points_csv
from ..solves.direct import METHODS
from ..solves.farfield import user_cache_dir
from .common import (Console, StageProgress, add_common, add_picture_size, add_tolerance, check_outputs, exr_size,
                     load_emitter, load_mesh, nonneg_int, positive_float, workers_arg)

NAME = "irradiance"


def add_parser(sub):
    irr = sub.add_parser("irradiance", help="irradiance / illuminance on receivers",
                         description="Irradiance (W/m2) or illuminance (lux) on receiver points or mesh patches.")
    add_common(irr, METHODS, "auto")
    add_tolerance(irr)
    flux = irr.add_mutually_exclusive_group(required=True)
    flux.add_argument("--flux-lm", type=positive_float, metavar="F", help="lamp flux in lumens (result in lux)")
    flux.add_argument("--flux-w", type=positive_float, metavar="F", help="lamp flux in watts (result in W/m2)")
    flux.add_argument("--exitance-w-m2", type=positive_float, metavar="M",
                      help="uniform emitter exitance in W/m2 (with 1, E is the form factor)")
    irr.add_argument("--receivers", required=True, metavar="POINTS.csv|MESH",
                     help="points CSV (x,y,z,nx,ny,nz) or a receiver mesh (.obj, .ply, .stl, .3ds)")
    irr.add_argument("--occluder", action="append", default=[], metavar="MESH.obj",
                     help="an opaque mesh that casts shadows (repeatable)")
    irr.add_argument("--patch-size", type=positive_float, metavar="METRES",
                     help="cut a receiver mesh into patches no longer than this (default: its triangles)")
    irr.add_argument("--emitter-patch-size", type=positive_float, metavar="METRES",
                     help="cut the emitter into patches no longer than this (default: its triangles)")
    irr.add_argument("--workers", type=workers_arg, default=None, metavar="N",
                     help="processes to split the receivers over (default: all cores, one per "
                          f"{api.MIN_RECEIVERS_PER_WORKER} receivers at most)")
    irr.add_argument("--out", required=True, metavar="RESULT.csv", help="per-receiver result CSV")
    irr.add_argument("--exr", metavar="LIGHTMAP.exr", help="float lightmap in the receiver mesh's UV space")
    irr.add_argument("--exr-size", type=exr_size, metavar="WxH", help="lightmap size, e.g. 1024x512")
    irr.add_argument("--exr-dilate", type=nonneg_int, default=2, metavar="N",
                     help="texels of edge padding around UV charts (default 2)")
    irr.add_argument("--png", metavar="OUT.png",
                     help="a plan view of the receiver mesh (OUT-facing+x.png ... per facing direction when it "
                          "has no single view), or a value chart of the points")
    add_picture_size(irr)
    far = irr.add_mutually_exclusive_group()
    far.add_argument("--far-field", type=positive_float, metavar="ERROR",
                     help="look up every receiver beyond the lamp's photometric distance for this relative "
                          "error (e.g. 0.01) in its full intensity table, whatever the cost; one process "
                          "(default: method auto decides, within the tolerance, when it pays; "
                          "solves/farfield.py)")
    far.add_argument("--no-far-field", action="store_true",
                     help="never use the intensity table: a z-buffer for every receiver")
    irr.add_argument("--no-cache", action="store_true",
                     help="do not read or write the far-field table cache (~/.cache/hemilux/farfield)")


def _far_field_off(args) -> str | None:
    """Why these options leave auto no far-field decision (None: auto decides)."""
    if args.no_far_field:
        return "off (--no-far-field)"
    if args.flux_lm is None and args.flux_w is None:
        return "needs --flux-lm or --flux-w"
    if args.emitter_patch_size is not None:
        return "needs the emitter's own triangles (no --emitter-patch-size)"
    if args.method != "auto" or args.resolution is not None:
        return "method or resolution given by hand (auto decides only with --method auto)"
    return None


def _check(args) -> str:
    """The options' own checks; returns the receivers' file suffix."""
    if args.exr_size is not None and args.exr is None:
        raise SolverError("--exr-size needs --exr LIGHTMAP.exr")
    rec_suffix = Path(args.receivers).suffix.lower()
    if rec_suffix not in (".csv", ".obj", ".ply", ".stl", ".3ds"):
        raise SolverError(f"receivers {args.receivers}: expected a points .csv or a .obj / .ply / .stl / "
                          f".3ds mesh")
    if args.exr is not None:
        if args.exr_size is None:
            raise SolverError("--exr needs --exr-size WxH (e.g. --exr-size 1024x512)")
        if rec_suffix == ".csv":
            raise SolverError("--exr needs a receiver mesh with UVs, not points")
        if Path(args.exr).suffix.lower() != ".exr":
            raise SolverError(f"--exr {args.exr}: the lightmap file name must end in .exr")
        if not available_backends():
            raise SolverError("--exr: no EXR writer: install the OpenEXR module (pip install openexr)")
    if args.png is not None and Path(args.png).suffix.lower() != ".png":
        raise SolverError(f"--png {args.png}: the file name must end in .png")
    if args.far_field is not None and (args.exitance_w_m2 is not None or args.emitter_patch_size is not None):
        raise SolverError("--far-field needs --flux-lm or --flux-w and no --emitter-patch-size")
    return rec_suffix


def _receivers(args, rec_suffix, console) -> api.Receivers:
    if rec_suffix == ".csv":
        points, normals = read_points_csv(args.receivers, args.unit)
        if args.patch_size is not None:
            console.info("note: --patch-size applies to receiver meshes; ignored for points")
        return api.points_receivers(points_m=points, normals=normals)
    rmesh = load_mesh(args.receivers, args.unit, "receivers", console)
    if args.exr is not None and rmesh.uv is None:
        raise SolverError(f"--exr: receiver mesh {args.receivers} has no UVs (every face needs "
                          f"texture coordinates)")
    return api.patch_receivers(mesh=rmesh, patch_size_m=args.patch_size)


def _picture_name(args) -> str:
    """The pictures' title: the receivers' file name without its suffix."""
    return Path(args.receivers).stem


def _inputs(args) -> dict:
    return {"emitter": str(args.emitter), "receivers": str(args.receivers),
            "occluders": [str(p) for p in args.occluder], "unit": args.unit,
            "flux_lm": args.flux_lm, "flux_w": args.flux_w, "exitance_w_m2": args.exitance_w_m2,
            "requested_method": args.method, "requested_resolution": args.resolution,
            "tolerance": args.tolerance, "patch_size_m": args.patch_size,
            "emitter_patch_size_m": args.emitter_patch_size, "flip_normals": args.flip_normals}


def run(args, console: Console) -> int:
    rec_suffix = _check(args)
    inputs = [args.emitter, args.receivers, *args.occluder]
    check_outputs({"--out": args.out, "--json": args.json, "--exr": args.exr}, inputs)
    emitter = load_emitter(args.emitter, args.unit, args.flip_normals, console)
    occluders = tuple(load_mesh(p, args.unit, "occluder", console) for p in args.occluder)
    receivers = _receivers(args, rec_suffix, console)
    if args.png:
        pngs = api.irradiance_picture_paths(receivers, args.png, _picture_name(args))
        check_outputs({"--out": args.out, "--json": args.json, "--exr": args.exr,
                       **{f"--png {p}": p for p in pngs}}, inputs)
    off = _far_field_off(args)
    far_field = args.far_field if args.far_field is not None else "off" if off else "auto"
    progress = StageProgress(args.quiet, console=console)
    try:
        run_ = api.irradiance(
            emitter=emitter, receivers=receivers, flux_lm=args.flux_lm, flux_w=args.flux_w,
            exitance_w_m2=args.exitance_w_m2, occluders=occluders, method=args.method,
            resolution=args.resolution, tolerance=args.tolerance, emitter_patch_size_m=args.emitter_patch_size,
            far_field=far_field, far_field_note=off, cache_dir=None if args.no_cache else user_cache_dir(),
            workers=args.workers or "auto", name=f"emitter {args.emitter}", info=progress.info,
            progress=progress)
    finally:
        progress.finish()
    result = run_.result
    console.warn_decisions(result.decisions)
    console.info(f"method: {result.method}"
                 + (f", resolution {result.resolution}" if result.resolution else "")
                 + (f" ({api.decisions_text(result.decisions)})" if result.decisions else ""))
    files = api.irradiance_files(run_, csv_path=args.out, json_path=args.json, exr_path=args.exr,
                                 exr_size=args.exr_size, exr_dilate=args.exr_dilate, inputs=_inputs(args))
    if args.png:
        files.update(api.irradiance_picture_files(run_, path=args.png, name=_picture_name(args),
                                                  long_side_px=args.png_size, info=console.info))
    api.write_files(files)
    if not args.json:
        _print_summary(args, run_)
    return 0


def _print_summary(args, run_: api.Irradiance) -> None:
    result, stats = run_.result, run_.stats
    label = "illuminance E [lux]" if result.unit == "lux" else "irradiance E [W/m2]"
    print(f"{label} on {len(run_.values)} {run_.receivers.kind}: min {stats['min']:.4g}  "
          f"mean {stats['mean']:.4g}  max {stats['max']:.4g}  U0 {stats['u0']:.3f}")
    if run_.flux_received is not None:
        print(f"flux received: {run_.flux_received:.4g} {run_.flux_unit} on "
              f"{float(run_.receivers.areas_m2.sum()):.4g} m2")
    est = result.error_estimate
    if est.get("rms") is not None:
        print(f"estimated error: RMS {100 * est['rms']:.2g} %, max {100 * est['max']:.2g} %"
              + (f" (tolerance {100 * args.tolerance:g} %)" if args.tolerance else ""))
    print(f"method: {result.method}" + (f", resolution {result.resolution}" if result.resolution else "")
          + f", {run_.seconds:.2f} s")
