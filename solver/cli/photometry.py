"""`python -m solver photometry`: the emitter's far-field intensity table as IES / EULUMDAT files,
and the luminaire datasheet with its UGR table.

Type C in the mesh's own coordinates: gamma 0 = -z (nadir), gamma 180 = +z, C0 = +x, C90 = +y
(solves/photometry.py). Writes OUT.ies (LM-63-2019, absolute photometry unless --relative), OUT.ldt
(EULUMDAT, cd/klm, its ten direct ratios computed), OUT.png (polar plot of C0-C180 and C90-C270 in
cd/klm, needs matplotlib) and SUMMARY.json (flux_emitted, flux_out, efficiency, max_intensity_cd,
beam_angle_deg, c_step, gamma_step, symmetry, photometric_centre, photometric_distance_m,
error_estimate, datasheet, ...), each when asked (at least one).
--tolerance REL picks the resolution for that relative RMS error of the table (photometry.choose_
resolution); --resolution fixes it (then, with --tolerance, only estimated). The photometric
distance (near field against the file on spheres of test points) is computed unless --no-distance.

The datasheet (solves/datasheet.py, docs/photometry_datasheet.md): --datasheet OUT.pdf (two A4
pages, and OUT-1.png, OUT-2.png; needs matplotlib), --ugr OUT.csv (the CIE 190 UGR table in the
catalogue layout), --ugr-spacing S (x H, default 0.25), --ugr-room XxY (that room's row on
stdout); its numbers go to the JSON as "datasheet" whenever the table is in cd. --from
LUMINAIRE.ldt|.ies does the same for a file a designer has, instead of computing a table, and
--ies / --ldt then convert it (an .ldt source: --ldt rewrites it with its direct ratios filled in).
"""
from __future__ import annotations

import argparse
import os
import re
from pathlib import Path

from .. import api
from ..accuracy.resolution import DEFAULT_TOLERANCE
from ..solves.glare import CATALOGUE_SPACING, UGR_ROOMS
from ..core.errors import SolverError
from ..formats.meshio import UNITS
from ..solves.photometry import PHOTOMETRY_METHODS, SYMMETRIES, check_steps
from ..report.tables import fmt_ugr
from .common import (Console, StageProgress, check_outputs, load_emitter, load_mesh, positive_float,
                     resolution_arg, tolerance_arg, workers_arg)

NAME = "photometry"


def add_parser(sub):
    p = sub.add_parser("photometry", help="far-field intensity table (IES, EULUMDAT) of a lamp",
                       description="Type C intensity distribution of an emitter (with occluders) from "
                                   "orthographic z-buffered views; IES LM-63-2019 and EULUMDAT files.")
    p.add_argument("--emitter", metavar="LAMP.obj", help="emitting mesh (.obj, .ply, .stl or .3ds)")
    p.add_argument("--scene", metavar="SCENE.toml",
                   help="instead of --emitter: a scene file (as the scene command's), solved with its "
                        "reflectances; the luminaire is every object, lamps at their exitance and "
                        "the other surfaces at their radiosity")
    p.add_argument("--workers", type=workers_arg, default=os.cpu_count() or 1, metavar="N",
                   help="processes for the scene solve of --scene (default: all cores)")
    flux = p.add_mutually_exclusive_group()
    flux.add_argument("--flux-lm", type=positive_float, metavar="F", help="lamp flux in lumens (table in cd)")
    flux.add_argument("--flux-w", type=positive_float, metavar="F", help="lamp flux in watts (table in W/sr)")
    p.add_argument("--occluder", action="append", default=[], metavar="MESH.obj",
                   help="an opaque mesh around the lamp: housing, reflector (repeatable)")
    p.add_argument("--unit", choices=tuple(UNITS), default=None, help="length unit of the meshes (default m)")
    p.add_argument("--flip-normals", action="store_true", help="reverse the emitter's triangle winding")
    p.add_argument("--c-step", type=positive_float, default=5.0, metavar="DEG",
                   help="C angle step, must divide 360 (default 5)")
    p.add_argument("--gamma-step", type=positive_float, default=2.5, metavar="DEG",
                   help="gamma angle step, must divide 180 (default 2.5)")
    p.add_argument("--resolution", type=resolution_arg, metavar="N",
                   help="pixels across the lamp's bounding sphere per view (default: chosen by --tolerance)")
    p.add_argument("--tolerance", type=tolerance_arg, default=DEFAULT_TOLERANCE, metavar="REL",
                   help=f"target relative RMS error of the table (of its maximum; default {DEFAULT_TOLERANCE:g}): "
                        "picks the resolution by a pilot at two resolutions; with --resolution only estimated")
    p.add_argument("--method", choices=PHOTOMETRY_METHODS, default="auto",
                   help="auto (analytic for a convex lamp without occluders), zbuffer, analytic")
    p.add_argument("--symmetry", choices=SYMMETRIES, default="auto",
                   help="auto (detected within 2 %% of the maximum), none, quadrant, bilateral, rotational")
    p.add_argument("--relative", action="store_true",
                   help="relative photometry: write the flux as lumens per lamp (default: absolute, -1)")
    p.add_argument("--no-distance", action="store_true", help="skip the photometric distance")
    p.add_argument("--from", dest="source_file", metavar="LUMINAIRE.ldt|.ies",
                   help="instead of --emitter / --scene: a photometric file a designer has (EULUMDAT or IES "
                        "LM-63): its datasheet, UGR table and JSON; --ies / --ldt convert it")
    p.add_argument("--ies", metavar="OUT.ies", help="IES LM-63-2019 file")
    p.add_argument("--ldt", metavar="OUT.ldt", help="EULUMDAT file (the ten direct ratios computed)")
    p.add_argument("--png", metavar="OUT.png", help="polar plot (needs matplotlib)")
    p.add_argument("--json", metavar="SUMMARY.json", help="JSON summary (with the datasheet's numbers)")
    p.add_argument("--datasheet", metavar="OUT.pdf",
                   help="the luminaire datasheet: OUT.pdf (two A4 pages) and OUT-1.png, OUT-2.png (needs matplotlib)")
    p.add_argument("--ugr", metavar="OUT.csv", help="the UGR table (CIE 190:2010 tabular method) as a catalogue CSV")
    p.add_argument("--ugr-spacing", type=spacing_arg, default=CATALOGUE_SPACING, metavar="S",
                   help=f"luminaire spacing of the UGR table in units of H (default {CATALOGUE_SPACING:g}, as "
                        "catalogues; 1 is CIE 190's worked example); 1/n H")
    p.add_argument("--ugr-room", type=room_arg, metavar="XxY",
                   help="print this room's UGR row (X and Y in units of H, one of the 19 CIE 190 rooms, e.g. 4x8)")
    p.add_argument("--quiet", action="store_true", help="no progress or information on stderr")


def spacing_arg(text: str) -> float:
    """A UGR luminaire spacing in units of H: 1/n, so that the grid fills every CIE 190 room."""
    value = positive_float(text)
    n = 1.0 / value
    if abs(n - round(n)) > 1e-9:
        raise argparse.ArgumentTypeError(f"{text}: the luminaires must fill every room side (2H ... 12H): "
                                         "give 1/n H, such as 0.25, 0.5 or 1")
    return value


def room_arg(text: str) -> tuple:
    m = re.fullmatch(r"\s*([0-9.]+)\s*[xX]\s*([0-9.]+)\s*", text)
    room = (float(m.group(1)), float(m.group(2))) if m else None
    if room not in UGR_ROOMS:
        raise argparse.ArgumentTypeError(f"{text!r}: not one of the 19 CIE 190 rooms (X x Y in units of H: "
                                         + ", ".join(f"{x:g}x{y:g}" for x, y in UGR_ROOMS) + ")")
    return room


def _check_matplotlib():
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise SolverError("--png needs the matplotlib package (pip install matplotlib)") from None


def _wants_datasheet(args) -> bool:
    """The datasheet is asked for (so a failure to build it is an error, not a note)."""
    return bool(args.datasheet or args.ugr or args.ugr_room)


def _check_outputs_asked(args) -> None:
    if not any((args.ies, args.ldt, args.png, args.json, args.datasheet, args.ugr, args.ugr_room)):
        raise SolverError("nothing to write: give --ies, --ldt, --png, --json, --datasheet, --ugr or --ugr-room")


def _sheet_outputs(args) -> dict:
    """The datasheet's and UGR table's files, checked: matplotlib and a .pdf name for --datasheet."""
    out = {"--ugr": args.ugr}
    if args.datasheet:
        pdf, *pngs = api.check_datasheet_output(args.datasheet)
        out.update({"--datasheet": str(pdf), **{f"--datasheet page {k}": str(p) for k, p in enumerate(pngs, 1)}})
    return out


def _check_sources(args):
    """--emitter with its flux, or --scene alone (its file gives meshes, unit and fluxes)."""
    if args.scene is not None:
        given = [o for o, v in (("--emitter", args.emitter), ("--flux-lm", args.flux_lm), ("--flux-w", args.flux_w),
                                ("--unit", args.unit), ("--flip-normals", args.flip_normals or None),
                                ("--occluder", args.occluder or None)) if v is not None]
        if given:
            raise SolverError(f"--scene takes the meshes, unit and fluxes from its file: drop {', '.join(given)}")
        return
    if args.emitter is None:
        raise SolverError("give --emitter LAMP.obj (with --flux-lm or --flux-w), --scene SCENE.toml or "
                          "--from LUMINAIRE.ldt|.ies")
    if args.flux_lm is None and args.flux_w is None:
        raise SolverError("--emitter needs --flux-lm F or --flux-w F")
    if args.flux_w is not None and _wants_datasheet(args):
        raise SolverError("--datasheet, --ugr and --ugr-room need the table in cd: give the flux with --flux-lm")
    args.unit = args.unit or "m"


def _source_names(args) -> list:
    if args.scene is not None:
        return [Path(args.scene).name]
    return [Path(args.emitter).name] + [Path(o).name for o in args.occluder]


def _table_options(args) -> dict:
    return dict(c_step_deg=args.c_step, gamma_step_deg=args.gamma_step, resolution=args.resolution,
                symmetry=args.symmetry, method=args.method, tolerance=args.tolerance)


def _of_scene(args, console, outputs):
    """(the Photometry of --scene, what its datasheet needs)."""
    sf = api.read_scene(args.scene, warn=console.warn)
    if not sf.scene.by_role("emitter"):
        raise SolverError(f"{args.scene}: the scene has no emitter")
    if sf.scene.flux_unit != "lm" and _wants_datasheet(args):
        raise SolverError(f"{args.scene}: --datasheet, --ugr and --ugr-room need the lamps' flux in lm")
    check_outputs(outputs, [args.scene, *sf.info["meshes"].values()])
    console.info(f"scene {args.scene}: {len(sf.scene.objects)} objects, {args.workers} worker(s)")
    progress = StageProgress(args.quiet, console=console)
    try:
        run_ = api.scene_photometry(scene=sf.scene, settings=sf.settings, workers=args.workers,
                                    **_table_options(args), info=progress.info, progress=progress)
    finally:
        progress.finish()
    if not args.no_distance:
        console.info("photometric distance: not computed for a scene (the near field of its reflecting "
                     "surfaces is the scene command's)")
    return run_, {"scene": sf.scene}


def _of_emitter(args, console, outputs):
    """(the Photometry of --emitter, what its datasheet needs)."""
    check_outputs(outputs, [args.emitter, *args.occluder])
    emitter = load_emitter(args.emitter, args.unit, args.flip_normals, console)
    occluders = tuple(load_mesh(p, args.unit, "occluder", console) for p in args.occluder)
    console.info(f"emitter {args.emitter}: {len(emitter.triangles)} triangles, {len(occluders)} occluder(s)")
    progress = StageProgress(args.quiet, console=console)
    try:
        run_ = api.photometry(emitter=emitter, flux_lm=args.flux_lm, flux_w=args.flux_w, occluders=occluders,
                              **_table_options(args), distance=not args.no_distance, info=progress.info,
                              progress=progress)
    finally:
        progress.finish()
    return run_, {"emitter": emitter}


def _datasheet(args, build):
    """(Datasheet or None, why not): built when asked for or for the JSON; a failure is an error
    when it was asked for, else a note in the JSON."""
    if not (_wants_datasheet(args) or args.json):
        return None, None
    try:
        return build(), None
    except SolverError as exc:
        if _wants_datasheet(args):
            raise
        return None, f"not computed: {exc}"


def _inputs(args) -> dict:
    return {"scene": args.scene, "emitter": args.emitter, "occluders": [str(o) for o in args.occluder],
            "unit": args.unit, "flux_lm": args.flux_lm, "flux_w": args.flux_w,
            "flip_normals": args.flip_normals, "requested_symmetry": args.symmetry,
            "requested_method": args.method, "requested_resolution": args.resolution,
            "tolerance": args.tolerance, "ugr_spacing": args.ugr_spacing}


def run(args, console: Console) -> int:
    _check_outputs_asked(args)
    if args.source_file is not None:
        return _run_file(args, console)
    check_steps(args.c_step, args.gamma_step, args.symmetry)
    if args.png:
        if Path(args.png).suffix.lower() != ".png":
            raise SolverError(f"--png {args.png}: the file name must end in .png")
        _check_matplotlib()
    _check_sources(args)
    outputs = {"--ies": args.ies, "--ldt": args.ldt, "--png": args.png, "--json": args.json, **_sheet_outputs(args)}
    run_, where = (_of_scene if args.scene is not None else _of_emitter)(args, console, outputs)
    console.warn_decisions(run_.result.decisions)
    if run_.scene is not None:
        console.warn_decisions(run_.scene.decisions)
    names = _source_names(args)
    ds, note = _datasheet(args, lambda: api.photometry_datasheet(run_, **where, name=Path(names[0]).stem,
                                                                 spacing=args.ugr_spacing))
    files = api.photometry_files(run_, names=names, ies_path=args.ies, ldt_path=args.ldt, png_path=args.png,
                                 json_path=args.json, relative=args.relative, inputs=_inputs(args),
                                 datasheet=ds, datasheet_note=note)
    if ds is not None:
        files.update(api.datasheet_files(ds, pdf_path=args.datasheet, ugr_path=args.ugr))
    api.write_files(files)
    _print_summary(args, run_)
    _print_datasheet(args, ds, note)
    return 0


def _run_file(args, console: Console) -> int:
    """--from LUMINAIRE.ldt|.ies: the datasheet, UGR table, JSON and conversions of a file."""
    given = [o for o, v in (("--emitter", args.emitter), ("--scene", args.scene), ("--flux-lm", args.flux_lm),
                            ("--flux-w", args.flux_w), ("--occluder", args.occluder or None), ("--unit", args.unit),
                            ("--flip-normals", args.flip_normals or None), ("--relative", args.relative or None),
                            ("--png", args.png), ("--resolution", args.resolution)) if v is not None]
    if given:
        raise SolverError(f"--from reads the table from the file: drop {', '.join(given)}")
    src = Path(args.source_file)
    if src.suffix.lower() not in (".ldt", ".ies"):
        raise SolverError(f"--from {src}: a photometric file must end in .ldt (EULUMDAT) or .ies (IES LM-63)")
    check_outputs({"--ies": args.ies, "--ldt": args.ldt, "--json": args.json, **_sheet_outputs(args)}, [src])
    ds, note = _datasheet(args, lambda: api.file_datasheet(src, spacing=args.ugr_spacing))
    inputs = {"from": str(src), "ugr_spacing": args.ugr_spacing}
    files = api.file_photometry_files(src, ies_path=args.ies, ldt_path=args.ldt, json_path=args.json,
                                      datasheet=ds, datasheet_note=note, inputs=inputs)
    if ds is not None:
        files.update(api.datasheet_files(ds, pdf_path=args.datasheet, ugr_path=args.ugr))
    api.write_files(files)
    console.info(f"photometric file {src}: " + (", ".join(str(p) for p in files) if files else "nothing written"))
    if ds is not None:
        print(f"{src.name}: lamp flux {ds.lamp_flux_lm:g} lm, luminaire flux {ds.luminaire_flux_lm:g} lm, "
              f"LOR {ds.lor:.4f}, DFF {ds.dff:.4f}; max {ds.max_intensity_cd_klm:g} cd/klm at C "
              f"{ds.max_direction_deg[0]:g}, gamma {ds.max_direction_deg[1]:g}")
    _print_datasheet(args, ds, note)
    return 0


def _print_datasheet(args, ds, note) -> None:
    """The UGR of the catalogues' reference room (4H x 8H, 70/50/20) and the --ugr-room row."""
    if ds is None:
        if note:
            print(f"datasheet {note}")
        return
    rooms = [tuple(r) for r in ds.ugr_rooms]
    head = f"UGR (CIE 190, spacing {ds.ugr_spacing:g} H, for {ds.lamp_flux_lm:g} lm)"
    row = ds.ugr[rooms.index((4.0, 8.0))]
    print(f"{head}, room 4H x 8H, 70/50/20: crosswise {fmt_ugr(row[0])}, endwise {fmt_ugr(row[5])}")
    if args.ugr_room is not None:
        x, y = args.ugr_room
        row = ds.ugr[rooms.index((x, y))]
        print(f"room {x:g}H x {y:g}H: " + ", ".join(f"{c} {fmt_ugr(v)}" for c, v in zip(ds.ugr_columns, row)))


def _print_summary(args, run_: api.Photometry) -> None:
    result, sres, dist, unit_flux = run_.result, run_.scene, run_.distance, run_.flux_unit
    print(f"flux out {result.flux_out:.5g} {unit_flux} of {result.flux_emitted:.5g} emitted: "
          f"efficiency {result.efficiency:.4f}")
    if sres is not None:
        print(f"light output ratio {run_.light_output_ratio:.4f} (the scene's exchange: "
              f"{sres.light_output_ratio:.4f}, escaped {sres.escaped_flux:.5g} {unit_flux})")
    c, g = result.max_direction_deg
    beam = "n/a" if result.beam_angle_deg is None else f"{result.beam_angle_deg:.1f} deg"
    print(f"max intensity {result.max_intensity_cd:.5g} {result.unit} at C {c:g}, gamma {g:g}; beam angle "
          f"{beam}; symmetry {result.symmetry}")
    est = result.error_estimate
    if est.get("rms") is not None:
        print(f"estimated table error: RMS {100 * est['rms']:.2g} %, max {100 * est['max']:.2g} % of I_max"
              + (f" (tolerance {100 * args.tolerance:g} %)" if args.tolerance else "")
              + (f"; resolution {result.resolution}" if result.resolution else ""))
    if dist is not None:
        pd = dist.photometric_distance_m
        print("photometric distance (1 %): " + (f"{pd:.4g} m" if pd is not None else
              f"not reached within {dist.distances_m[-1]:.3g} m (error there {dist.max_error[-1]:.2%})"))
    print(f"{run_.seconds:.1f} s")
