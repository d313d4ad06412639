"""The batch command, one handler for both entry points:

    blender -c hemilux compute SCENE.blend --out DIR [options]        (registered by the add-on)
    python tools/blender_cli.py compute SCENE.blend --out DIR [options]  (the bpy module only)

Without --emitter / --receiver the roles come from the objects' properties; --flux-lm / --flux-w
set the lamp's flux and with it the unit (lux / W/m2). Exit codes: 0 done, 1 error, 2 usage.
"""
from __future__ import annotations

import argparse
import os
import traceback

import bpy

from .. import solver
from . import ops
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
    c.add_argument("--emitter", metavar="NAME", help="the lamp object (default: the object whose role "
                                                      "is Emitter)")
    flux = c.add_mutually_exclusive_group()
    flux.add_argument("--flux-lm", type=float, metavar="F", help="the lamp's flux in lumens: results in lux")
    flux.add_argument("--flux-w", type=float, metavar="F", help="the lamp's flux in watts: results in W/m2")
    c.add_argument("--receiver", action="append", metavar="NAME",
                   help="a receiver object; repeat for several (default: the objects whose role is "
                        "Receiver)")
    c.add_argument("--no-escape", action="store_true", help="skip the lamp's escape efficiency")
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


def _configure(a) -> None:
    scene = bpy.context.scene
    s = scene.hemilux
    if a.emitter:
        _set_role("EMITTER", [_object(a.emitter)])
    if a.receiver:
        _set_role("RECEIVER", [_object(n) for n in a.receiver])
    if a.flux_lm is not None or a.flux_w is not None:
        emitters = ops.role_objects(scene)[0]
        if len(emitters) != 1:
            raise solver.SolverError("--flux-lm / --flux-w need exactly one emitter (use --emitter)")
        hx = emitters[0].hemilux
        hx.flux, hx.flux_unit = (a.flux_lm, "LM") if a.flux_lm is not None else (a.flux_w, "W")
        s.unit = "LUX" if a.flux_lm is not None else "W_M2"
    if a.method:
        s.method = a.method
    if a.resolution is not None:
        s.resolution = a.resolution
    if a.no_escape:
        s.compute_escape = False
    s.write_files = True
    s.output_folder = os.path.abspath(a.out)


def _print_summary(inp, out) -> None:
    unit = UNIT_TEXT[inp.unit]
    irr = out.irradiance
    print(f"hemilux: {inp.emitter_name}, {irr.method}"
          f"{f' {irr.resolution}' if irr.resolution else ''}, {out.seconds:.1f} s, {unit}")
    if out.escape is not None:
        print(f"escape efficiency: {out.escape.escape_fraction:.4f}")
    print(f"{'receiver':24s} {'patches':>8s} {'min':>11s} {'mean':>11s} {'max':>11s} {'U0':>6s}")
    for rec, ro in zip(inp.receivers, out.receivers):
        st = ro.stats
        print(f"{rec.name:24s} {len(rec.patches):8d} {st['min']:11.4g} {st['mean']:11.4g} "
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
