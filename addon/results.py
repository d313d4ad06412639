"""numpy -> bpy and files: attributes, false colour, result copies, the summary, EXR/PNG/CSV.

Where the attributes go. Values are computed at patch centroids (what the CSV and the EXR hold).

* On the receiver's own mesh when its faces are the patches: a triangle mesh, every triangle within
  the patch size, no modifier that changes the topology. `<name>_face` (FACE) is then exactly the
  solver's value of each face; `<name>` (POINT) is the area-weighted mean of the faces around
  each vertex, which Blender interpolates smoothly.
* Otherwise on a result copy `<receiver>_hemilux`: one face per patch with its own three
  vertices, a child of the receiver (which is hidden in the viewport), in the receiver's
  collections. `<name>` (POINT) and `<name>_face` (FACE) both hold exactly the patch's value.
  A rerun replaces the copy's mesh; the user's mesh is never touched.

Either way face i of the result mesh is patch i, which is row i of the receiver's CSV.
`<name>` is `illuminance_lux` or `irradiance_w_m2` (the total), with the same pair for its parts,
`illuminance_direct_lux` / `illuminance_indirect_lux` (or `irradiance_direct_w_m2` /
`irradiance_indirect_w_m2`; indirect is 0 in a direct solve); the FLOAT_COLOR POINT attribute
COLOUR_ATTRIBUTE holds the false colour of `<name>`. A grid object gets the three POINT
attributes (no `_face`) on its own vertices.
"""
from __future__ import annotations

import json
import os

import bpy
import numpy as np
from mathutils import Matrix

from .. import solver
from ..solver import api
from ..solver.formats.exr import write_exr
from ..solver.formats.meshio import result_csv_text
from . import colour, scene_io
from .props import ATTRIBUTE, PART_ATTRIBUTES, UNIT_TEXT

COPY_SUFFIX = "_hemilux"
COLOUR_ATTRIBUTE = "hemilux_colour"
_ALL = (*ATTRIBUTE.values(), *(a for parts in PART_ATTRIBUTES.values() for a in parts))
RESULT_ATTRIBUTES = (*_ALL, *(a + "_face" for a in _ALL), COLOUR_ATTRIBUTE)
SUMMARY_FILE = "hemilux_summary.json"


# --- files -----------------------------------------------------------------------------------

def exr_header(inp, out, k: int) -> dict:
    """The EXR header attributes of receiver k (strings, ints and floats)."""
    st = out.receivers[k].stats
    head = {"hemilux:unit": UNIT_TEXT[inp.unit], "hemilux:method": out.method,
            "hemilux:resolution": int(out.resolution or 0), "hemilux:receiver": inp.receivers[k].name,
            "hemilux:emitter": inp.emitter_name,
            "hemilux:patches": len(inp.receivers[k].patches)}
    head.update({f"hemilux:{key}": float(st[key]) for key in ("min", "mean", "max", "u0")})
    return head


def _picture_options(inp, out) -> dict:
    """The plan views' colours: the panel's scale type and map, and its scale only when it is
    fixed (an automatic scale is each picture's own range)."""
    c = inp.colour
    fixed = tuple(out.scale) if c["scale_mode"] == "FIXED" else None
    return {"scale": fixed, "scale_type": c["scale_type"], "colour_map": c["colour_map"],
            "long_side_px": inp.picture_size}


def receiver_picture_files(inp, out, rec, ro, base) -> dict:
    """{path: writer} of a receiver's pictures: its plan views (solver/report/pictures.py: one, or
    one per facing direction); for a curved receiver, which has none, its UV lightmap preview."""
    files = api.receiver_picture_files(rec.name, rec.patches.corners, ro.values, base=base, unit=UNIT_TEXT[inp.unit],
                                       info=inp.warnings.append, **_picture_options(inp, out))
    if files or ro.lightmap is None:
        return files
    kind, cmap = inp.colour["scale_type"], inp.colour["colour_map"]
    rgb = colour.preview_image(np.where(ro.covered, ro.lightmap, np.nan), *out.scale, kind, cmap, UNIT_TEXT[inp.unit])
    return {base + ".png": lambda tmp, rgb=rgb: colour.write_png(tmp, rgb)}


def write_files(inp, out) -> list:
    """Write the CSV, EXR and pictures of every receiver and grid and the JSON summary, all or
    none (solver.api.write_files); returns the paths written per receiver and grid."""
    if inp.out_dir is None:
        return [[] for _ in inp.receivers + inp.grids]
    files, written = {}, []
    for k, (rec, ro) in enumerate(zip(inp.receivers, out.receivers)):
        base = os.path.join(inp.out_dir, rec.file_stem)
        if out.scene is not None:  # with E_direct and E_indirect, as the scene command writes
            mine = {base + ".csv": api.text_writer(api.surface_csv_text(out.scene.receivers[k]))}
        else:
            mine = {base + ".csv": api.text_writer(result_csv_text(rec.patches.centroids, rec.patches.normals,
                                                                   ro.values))}
        if ro.lightmap is not None:
            mine[base + ".exr"] = lambda tmp, k=k, lm=ro.lightmap: write_exr(tmp, lm, exr_header(inp, out, k))
        mine.update(receiver_picture_files(inp, out, rec, ro, base))
        files.update(mine)
        written.append(list(mine))
    for k, (g, go) in enumerate(zip(inp.grids, out.grids)):
        base = os.path.join(inp.out_dir, g.file_stem)
        mine = {base + ".csv": api.text_writer(api.surface_csv_text(out.scene.grids[k]))}
        mine.update(api.grid_picture_files(g.name, g.points, go.values, normals=g.normals, base=base,
                                           unit=UNIT_TEXT[inp.unit], info=inp.warnings.append,
                                           **_picture_options(inp, out)))
        files.update(mine)
        written.append(list(mine))
    files[os.path.join(inp.out_dir, SUMMARY_FILE)] = api.text_writer(json.dumps(summary_dict(inp, out), indent=2))
    try:
        os.makedirs(inp.out_dir, exist_ok=True)
    except OSError as ex:
        raise solver.SolverError(f"cannot create the output folder {inp.out_dir}: {ex.strerror}") from None
    api.write_files(files)
    return written


def summary_dict(inp, out) -> dict:
    irr, sc = out.irradiance, out.scene
    doc = {
        "unit": UNIT_TEXT[inp.unit], "method": out.method, "resolution": out.resolution,
        "decisions": _plain(out.decisions),
        "emitters": [{"name": e.name, **e.flux, "reflectance": e.reflectance} for e in inp.emitters],
        "emitter": inp.emitter_name, **(inp.flux if len(inp.emitters) == 1 else {}),
        "emitter_area_m2": None if irr is None else irr.emitter_area_m2,
        "occluders": inp.occluder_names, "interreflections": inp.interreflections,
        "tolerance": inp.tolerance, "error_estimate": _plain(out.error_estimate),
        "escape_fraction": None if out.escape is None else float(out.escape.escape_fraction),
        "seconds": round(out.seconds, 3),
        "receivers": [{"name": r.name, "file": r.file_stem, "patches": len(r.patches),
                       "on_own_mesh": r.on_own_mesh, "reflectance": r.reflectance,
                       **{k: float(v) for k, v in o.stats.items()}}
                      for r, o in zip(inp.receivers, out.receivers)],
        "grids": [{"name": g.name, "file": g.file_stem, "points": len(g.points),
                   **{k: float(v) for k, v in o.stats.items()}} for g, o in zip(inp.grids, out.grids)],
    }
    if sc is not None:
        names = out.object_names
        doc["energy_balance"] = {
            "flux_unit": sc.flux_unit, "emitted_flux": sc.emitted_flux,
            "absorbed_flux": {names.get(k, k): v for k, v in sc.absorbed_flux.items()},
            "escaped_flux": sc.escaped_flux, "residual_flux": sc.residual_flux,
            "balance_error": sc.balance_error, "iterations": sc.iterations, "converged": sc.converged,
            "light_output_ratio": sc.light_output_ratio, "escaped_over_emitted": sc.escaped_over_emitted}
    return doc


def _plain(d) -> dict:
    """A dict fit for JSON: numbers, strings and booleans as they are, nested dicts kept."""
    out = {}
    for k, v in (d or {}).items():
        if isinstance(v, dict):
            out[str(k)] = _plain(v)
        elif isinstance(v, (list, tuple)):
            out[str(k)] = [x if isinstance(x, (int, float, str, bool)) else str(x) for x in v]
        elif v is None or isinstance(v, (int, float, str, bool)):
            out[str(k)] = v
        elif isinstance(v, (np.integer, np.floating)):
            out[str(k)] = v.item()
        else:
            out[str(k)] = str(v)
    return out


LOR_MIN_ESCAPED = 0.01  # the light output ratio is shown when this share of the flux leaves the scene


def shows_lor(sc) -> bool:
    """A luminaire (or an open scene): enough light escapes for a light output ratio to mean
    something; in a closed room it is ~0 and not shown."""
    return sc.escaped_over_emitted >= LOR_MIN_ESCAPED


# --- attributes ------------------------------------------------------------------------------

def false_colour_rgba(values, lo, hi, kind, cmap) -> np.ndarray:
    """(N*4,) float32 linear RGBA for a FLOAT_COLOR attribute."""
    rgb = colour.to_linear(colour.colour_map(colour.normalise(values, lo, hi, kind), cmap))
    return np.column_stack([rgb, np.ones(len(rgb))]).astype(np.float32).ravel()


def _set_attribute(mesh, name, domain, values) -> None:
    a = mesh.attributes.new(name, "FLOAT", domain)
    a.data.foreach_set("value", np.asarray(values, np.float32))


def _set_results(mesh, fields: dict, scale_args) -> None:
    """fields: attribute name -> (per point, per face); the first is the total, whose point
    values get the false colour."""
    for name, (point, face) in fields.items():
        _set_attribute(mesh, name, "POINT", point)
        if face is not None:  # grids: values at the vertices only
            _set_attribute(mesh, name + "_face", "FACE", face)
    point = next(iter(fields.values()))[0]
    ca = mesh.color_attributes.new(COLOUR_ATTRIBUTE, "FLOAT_COLOR", "POINT")
    ca.data.foreach_set("color", false_colour_rgba(point, *scale_args))
    mesh.color_attributes.active_color = ca
    mesh.color_attributes.render_color_index = mesh.color_attributes.active_color_index
    mesh.update()


def _parts(unit, ro) -> dict:
    """attribute name -> patch values: total, direct, indirect."""
    direct, indirect = PART_ATTRIBUTES[unit]
    return {ATTRIBUTE[unit]: ro.values, direct: ro.direct, indirect: ro.indirect}


def remove_result_attributes(mesh) -> None:
    for name in RESULT_ATTRIBUTES:
        a = mesh.attributes.get(name)
        if a is not None:
            mesh.attributes.remove(a)


def point_values_own_mesh(rec, values) -> np.ndarray:
    """Per vertex: the area-weighted mean of the patches (faces) that share it."""
    n = rec.topology[0]
    idx = rec.patch_vertices.ravel()
    w = np.repeat(rec.patches.areas, 3)
    num = np.bincount(idx, weights=w * np.repeat(values, 3), minlength=n)
    den = np.bincount(idx, weights=w, minlength=n)
    return np.divide(num, den, out=np.zeros(n), where=den > 0)


def _write_own_mesh(mesh, rec, ro, unit, scale_args) -> None:
    remove_result_attributes(mesh)
    fields = {}
    for name, values in _parts(unit, ro).items():
        face = np.zeros(rec.topology[1])
        face[rec.patch_polygon] = values
        fields[name] = (point_values_own_mesh(rec, values), face)
    _set_results(mesh, fields, scale_args)


def _patch_mesh(name, rec, ro, unit, scale_args):
    """A new mesh with one face per patch (three vertices of its own), in the receiver's local
    coordinates, with the patches' UVs and the result attributes."""
    p = rec.patches
    P = len(p)
    # in a mirrored receiver's local space the winding flips back (see scene_io.read_geometry)
    order = slice(None, None, -1) if np.linalg.det(rec.local_from_world[:3, :3]) < 0 else slice(None)
    world = p.corners[:, order].reshape(-1, 3)
    local = world @ rec.local_from_world[:3, :3].T + rec.local_from_world[:3, 3]
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(3 * P)
    mesh.loops.add(3 * P)
    mesh.polygons.add(P)
    mesh.vertices.foreach_set("co", local.astype(np.float32).ravel())
    mesh.polygons.foreach_set("loop_start", np.arange(0, 3 * P, 3, dtype=np.int32))
    mesh.loops.foreach_set("vertex_index", np.arange(3 * P, dtype=np.int32))
    mesh.update(calc_edges=True)
    if p.uv is not None:
        uv = mesh.uv_layers.new(name="UVMap")
        uv.data.foreach_set("uv", p.uv[:, order].reshape(-1).astype(np.float32))
    _set_results(mesh, {n: (np.repeat(v, 3), v) for n, v in _parts(unit, ro).items()}, scale_args)
    return mesh


def result_copies(receiver) -> list:
    """The result copies hemilux made for `receiver`."""
    return [ob for ob in bpy.data.objects if ob.hemilux.result_of == receiver]


def _remove_object(ob) -> None:
    mesh = ob.data
    bpy.data.objects.remove(ob)
    if mesh is not None and mesh.users == 0:
        bpy.data.meshes.remove(mesh)


def _write_copy(context, receiver, rec, ro, unit, scale_args):
    name = receiver.name + COPY_SUFFIX
    mesh = _patch_mesh(name, rec, ro, unit, scale_args)
    old = result_copies(receiver)
    for extra in old[1:]:
        _remove_object(extra)
    if old:
        ob = old[0]
        previous, ob.data = ob.data, mesh
        if previous.users == 0:
            bpy.data.meshes.remove(previous)
    else:
        ob = bpy.data.objects.new(name, mesh)
        ob.hemilux.result_of = receiver
    if ob.name not in context.scene.objects:  # new, or deleted by the user but still referenced
        for coll in receiver.users_collection or (context.scene.collection,):
            coll.objects.link(ob)
    mesh.name = name
    ob.parent = receiver
    ob.matrix_parent_inverse = Matrix.Identity(4)
    ob.matrix_basis = Matrix.Identity(4)
    ob.hemilux.role = "NONE"
    try:
        receiver.hide_set(True)  # the copy lies on the receiver's surface
        ob.hide_set(False)
    except RuntimeError:  # not in the current view layer
        pass
    return ob


# --- apply -----------------------------------------------------------------------------------

def _targets(scene, inp) -> list:
    """The receivers, checked against what was gathered (a modal run lets the user edit meanwhile)."""
    obs = []
    for rec in inp.receivers:
        ob = scene.objects.get(rec.name)
        if ob is None:
            raise solver.SolverError(f"{rec.name} was deleted or renamed during the computation: "
                                     f"nothing was changed, compute again")
        if ob.mode != "OBJECT":
            raise solver.SolverError(f"{ob.name} is in {ob.mode.title()} Mode: nothing was changed")
        if rec.on_own_mesh and (ob.type != "MESH" or scene_io.mesh_topology(ob.data) != rec.topology):
            raise solver.SolverError(f"{ob.name}'s mesh changed during the computation: nothing was "
                                     f"changed, compute again")
        obs.append(ob)
    return obs


def _grid_targets(scene, inp) -> list:
    obs = []
    for g in inp.grids:
        ob = scene.objects.get(g.name)
        if ob is None or ob.type != "MESH" or len(ob.data.vertices) != len(g.points):
            raise solver.SolverError(f"{g.name} was deleted or changed during the computation: "
                                     f"nothing was changed, compute again")
        obs.append(ob)
    return obs


def apply(context, inp, out) -> None:
    """Write the files, then the results into the scene. Everything that can fail is checked or
    written before the scene is touched, so an error leaves the scene as it was."""
    scene = context.scene
    obs = _targets(scene, inp)
    grid_obs = _grid_targets(scene, inp)
    files = write_files(inp, out)
    scale_args = (*out.scale, inp.colour["scale_type"], inp.colour["colour_map"])
    displays = []
    for ob, rec, ro in zip(obs, inp.receivers, out.receivers):
        if rec.on_own_mesh:
            copies = result_copies(ob)
            for copy in copies:
                _remove_object(copy)
            if copies and ob.name in context.view_layer.objects:
                ob.hide_set(False)  # it was hidden behind its copy
            _write_own_mesh(ob.data, rec, ro, inp.unit, scale_args)
            displays.append(ob)
        else:
            if ob.type == "MESH":
                remove_result_attributes(ob.data)
            displays.append(_write_copy(context, ob, rec, ro, inp.unit, scale_args))
    for ob, g in zip(grid_obs, out.grids):
        remove_result_attributes(ob.data)
        fields = {n: (v, None) for n, v in _parts(inp.unit, g).items()}
        _set_results(ob.data, fields, scale_args)
    _store_summary(scene, inp, out, obs + grid_obs, displays + grid_obs, files)


def _store_summary(scene, inp, out, obs, displays, files) -> None:
    r = scene.hemilux.results
    r.valid = True
    r.unit, r.attribute = UNIT_TEXT[inp.unit], ATTRIBUTE[inp.unit]
    r.method, r.resolution = out.method, int(out.resolution or 0)
    r.emitter = inp.emitter_name
    r.escape_fraction = -1.0 if out.escape is None else float(out.escape.escape_fraction)
    r.seconds = out.seconds
    r.output_dir = inp.out_dir or ""
    est = out.error_estimate or {}
    r.error_rms = -1.0 if est.get("rms") is None else float(est["rms"])
    r.error_max = -1.0 if est.get("max") is None else float(est["max"])
    r.error_method = str(est.get("method", ""))
    sc = out.scene
    r.scene_solve = sc is not None
    r.absorbed.clear()
    if sc is not None:
        r.flux_unit = sc.flux_unit
        r.emitted_flux, r.escaped_flux = sc.emitted_flux, sc.escaped_flux
        r.residual_flux, r.balance_error = sc.residual_flux, sc.balance_error
        r.iterations, r.converged = sc.iterations, sc.converged
        r.light_output_ratio = float(sc.light_output_ratio) if shows_lor(sc) else -1.0
        for key, flux in sc.absorbed_flux.items():
            row = r.absorbed.add()
            row.name, row.flux = out.object_names.get(key, key), float(flux)
    else:
        r.light_output_ratio = -1.0
    r.receivers.clear()
    for ob, disp, rec, ro, fl in zip(obs, displays, inp.receivers + inp.grids,
                                     out.receivers + out.grids, files):
        item = r.receivers.add()
        item.name, item.receiver, item.display = rec.name, ob, disp
        item.patches = len(getattr(rec, "patches", None) or rec.points)
        item.minimum, item.mean = ro.stats["min"], ro.stats["mean"]
        item.maximum, item.u0 = ro.stats["max"], ro.stats["u0"]
        item.files = ";".join(fl)
    _store_legend(r, *out.scale, inp.colour["scale_type"], inp.colour["colour_map"])


def _store_legend(r, lo, hi, kind, cmap) -> None:
    r.scale_lo, r.scale_hi, r.scale_type, r.colour_map = lo, hi, kind, cmap
    ticks = colour.legend_ticks(lo, hi, kind)
    rgb = colour.colour_map(colour.normalise(ticks, lo, hi, kind), cmap)
    r.legend.clear()
    for v, c in zip(ticks, rgb):
        row = r.legend.add()
        row.value, row.colour = float(v), tuple(float(x) for x in c)


def recolour(scene) -> None:
    """Colour the last results again with the scene's current colour scale and map."""
    s, r = scene.hemilux, scene.hemilux.results
    meshes = [item.display.data for item in r.receivers
              if item.display is not None and item.display.type == "MESH"
              and item.display.data.attributes.get(r.attribute) is not None]
    if not meshes:
        raise solver.SolverError("no result attributes found: compute first")

    def values(mesh, name):
        a = mesh.attributes[name]
        v = np.empty(len(a.data), np.float32)
        a.data.foreach_get("value", v)
        return v

    patch_values = np.concatenate([values(m, r.attribute + "_face" if m.attributes.get(r.attribute + "_face")
                                          else r.attribute) for m in meshes])
    lo, hi = colour.scale_range(patch_values, s.scale_mode, s.scale_min, s.scale_max, s.scale_type)
    for mesh in meshes:
        ca = mesh.color_attributes.get(COLOUR_ATTRIBUTE)
        if ca is not None:
            ca.data.foreach_set("color", false_colour_rgba(values(mesh, r.attribute), lo, hi,
                                                           s.scale_type, s.colour_map))
        mesh.update()
    _store_legend(r, lo, hi, s.scale_type, s.colour_map)
