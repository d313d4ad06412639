"""The batch command, one handler for both entry points:

    blender -c hemilux compute SCENE.blend --out DIR [options]        (registered by the add-on)
    python tools/blender_cli.py compute SCENE.blend --out DIR [options]  (the bpy module only)

Without --emitter / --receiver / --grid the roles come from the objects' properties. --emitter
NAME[=FLUX] may be repeated (several lamps, each with its flux); --flux-lm / --flux-w set the flux
of a single lamp and with it the unit (lux / W/m2), --flux-unit the unit of the NAME=FLUX values.
--interreflections / --no-indirect switch the scene's Interreflections on / off; --tolerance sets
the target relative RMS error of the direct light. Exit codes: 0 done, 1 error, 2 usage.
"""
from __future__ import annotations

import argparse
import os
import traceback

import bpy

from .. import solver
from . import ops, results
from .props import UNIT_TEXT

PROGS = {"blender": "blender -c hemilux", "python": "python tools/blender_cli.py"}
_handles = []


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description="hemilux: illuminance from lamp meshes")
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("compute", help="compute a .blend scene and write EXR, PNG and CSV per receiver",
                       description="Compute the illuminance of a .blend scene; write an EXR lightmap, "
                                   "a PNG preview and a CSV (x,y,z,nx,ny,nz,E) per receiver and "
                                   "hemilux_summary.json into --out.")
    c.add_argument("blend", help="the .blend file")
    c.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    c.add_argument("--save", metavar="OUT.blend", help="also save the scene with the results")
    c.add_argument("--method", choices=solver.METHODS, help="form factor method (default: the scene's)")
    c.add_argument("--resolution", type=int, metavar="N", help="hemicube / image-plane resolution")
    c.add_argument("--emitter", action="append", metavar="NAME[=FLUX]",
                   help="a lamp object, optionally with its flux (in --flux-unit); repeat for several "
                        "(default: the objects whose role is Emitter)")
    c.add_argument("--flux-unit", choices=("lm", "W"), help="unit of the --emitter NAME=FLUX values "
                                                            "(default lm): lm gives lux, W gives W/m2")
    flux = c.add_mutually_exclusive_group()
    flux.add_argument("--flux-lm", type=float, metavar="F", help="the lamp's flux in lumens: results in lux")
    flux.add_argument("--flux-w", type=float, metavar="F", help="the lamp's flux in watts: results in W/m2")
    c.add_argument("--receiver", action="append", metavar="NAME",
                   help="a receiver object; repeat for several (default: the objects whose role is "
                        "Receiver)")
    c.add_argument("--grid", action="append", metavar="NAME",
                   help="a grid object (measurement points at its vertices); repeat for several")
    c.add_argument("--no-escape", action="store_true", help="skip the lamp's escape efficiency")
    ind = c.add_mutually_exclusive_group()
    ind.add_argument("--interreflections", action="store_true",
                     help="light reflected between surfaces (reflectances from the materials)")
    ind.add_argument("--no-indirect", action="store_true", help="direct light only")
    c.add_argument("--tolerance", type=float, metavar="REL",
                   help="target relative RMS error of the direct light (default: the scene's, 0.005)")
    return p


def _object(name):
    ob = bpy.data.objects.get(name)
    if ob is None or ob.name not in bpy.context.scene.objects:
        raise solver.SolverError(f"no object named {name!r} in the scene")
    return ob


def _set_role(role, chosen) -> None:
    """Give `role` to exactly the objects in `chosen` (others with that role lose it)."""
    for ob in bpy.context.scene.objects:
        if ob.hemilux.role == role and ob not in chosen:
            ob.hemilux.role = "NONE"
    for ob in chosen:
        ob.hemilux.role = role


def _emitter_arg(text):
    name, sep, flux = text.rpartition("=")
    if not sep:
        return text, None
    try:
        value = float(flux)
    except ValueError:
        raise solver.SolverError(f"--emitter {text}: the flux after '=' must be a number") from None
    if not value > 0:
        raise solver.SolverError(f"--emitter {text}: the flux must be positive")
    return name, value


def _configure(a) -> None:
    scene = bpy.context.scene
    s = scene.hemilux
    if a.emitter:
        given = [_emitter_arg(t) for t in a.emitter]
        _set_role("EMITTER", [_object(n) for n, _ in given])
        unit = a.flux_unit or "lm"
        for n, flux in given:
            if flux is not None:
                hx = _object(n).hemilux
                hx.flux, hx.flux_unit = flux, "LM" if unit == "lm" else "W"
                s.unit = "LUX" if unit == "lm" else "W_M2"
    if a.receiver:
        _set_role("RECEIVER", [_object(n) for n in a.receiver])
    if a.grid:
        _set_role("GRID", [_object(n) for n in a.grid])
    if a.flux_lm is not None or a.flux_w is not None:
        emitters = ops.role_objects(scene)[0]
        if len(emitters) != 1:
            raise solver.SolverError("--flux-lm / --flux-w need exactly one emitter; give several "
                                     "lamps their fluxes as --emitter NAME=FLUX")
        hx = emitters[0].hemilux
        hx.flux, hx.flux_unit = (a.flux_lm, "LM") if a.flux_lm is not None else (a.flux_w, "W")
        s.unit = "LUX" if a.flux_lm is not None else "W_M2"
    if a.method:
        s.method = a.method
    if a.resolution is not None:
        s.resolution = a.resolution
    if a.no_escape:
        s.compute_escape = False
    if a.interreflections or a.no_indirect:
        s.interreflections = bool(a.interreflections)
    if a.tolerance is not None:
        if not 1e-4 <= a.tolerance <= 0.5:
            raise solver.SolverError(f"--tolerance {a.tolerance:g}: choose a value in 0.0001..0.5")
        s.tolerance = a.tolerance
    s.write_files = True
    s.output_folder = os.path.abspath(a.out)


def _print_summary(inp, out) -> None:
    unit = UNIT_TEXT[inp.unit]
    print(f"hemilux: {inp.emitter_name}, {out.method}"
          f"{f' {out.resolution}' if out.resolution else ''}, {out.seconds:.1f} s, {unit}")
    if out.escape is not None:
        print(f"escape efficiency: {out.escape.escape_fraction:.4f}")
    est = out.error_estimate or {}
    if est.get("rms") is not None:
        print(f"estimated error: {est['rms']:.4f} RMS, {est['max']:.4f} max (relative)")
    sc = out.scene
    if sc is not None:
        fu = sc.flux_unit
        print(f"energy balance ({fu}): emitted {sc.emitted_flux:.6g}, escaped {sc.escaped_flux:.6g}, "
              f"residual {sc.residual_flux:.3g}, error {sc.balance_error:.3g}, {sc.iterations} iteration(s)")
        for key, flux in sc.absorbed_flux.items():
            print(f"  absorbed by {out.object_names.get(key, key)}: {flux:.6g}")
        if results.shows_lor(sc):
            print(f"light output ratio: {sc.light_output_ratio:.4f}")
    print(f"{'receiver':24s} {'patches':>8s} {'min':>11s} {'mean':>11s} {'max':>11s} {'U0':>6s}")
    for rec, ro in zip(inp.receivers + inp.grids, out.receivers + out.grids):
        st = ro.stats
        n = len(rec.patches) if hasattr(rec, "patches") else len(rec.points)
        print(f"{rec.name:24s} {n:8d} {st['min']:11.4g} {st['mean']:11.4g} "
              f"{st['max']:11.4g} {st['u0']:6.3f}")
    for w in inp.warnings:
        print(f"warning: {w}")
    print(f"files in {inp.out_dir}")


def main(argv, prog: str = PROGS["blender"]) -> int:
    try:
        a = build_parser(prog).parse_args(argv)
    except SystemExit as ex:  # --help, or a usage error (argparse printed it)
        return int(ex.code or 0)
    if not os.path.isfile(a.blend):
        print(f"error: {a.blend}: no such file")
        return 1
    try:
        bpy.ops.wm.open_mainfile(filepath=os.path.abspath(a.blend))
        _configure(a)
        inp, out = ops.compute(bpy.context)
    except solver.SolverError as ex:
        print(f"error: {ex}")
        return 1
    except Exception:  # noqa: BLE001  (a bug: show it, fail)
        traceback.print_exc()
        return 1
    _print_summary(inp, out)
    if a.save:
        bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(a.save), compress=True)
        print(f"saved {a.save}")
    return 0


def _blender_command(argv) -> int:
    return main(argv, PROGS["blender"])


def register():
    _handles.append(bpy.utils.register_cli_command("hemilux", _blender_command))


def unregister():
    while _handles:
        bpy.utils.unregister_cli_command(_handles.pop())
