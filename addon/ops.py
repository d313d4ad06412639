"""Operators, and the computation they run.

A computation (a Job) has three phases, so that Cancel or an error leaves the scene as it was:

    gather(context)  -> Inputs     read the scene (bpy -> numpy), check everything, change nothing
    solve(inputs)    -> Outcome    a generator: the solver in chunks, the escape efficiency, the
                                   lightmaps; numpy only, yields (fraction, status) as it goes
    results.apply()                write the files, then the attributes and result copies

The panel's button steps the Job from a modal timer, about TICK_S of work per tick, so Blender
stays responsive; `execute()` (scripts, the command line, background mode) runs it at once.
"""
from __future__ import annotations

import os
import tempfile
import time
import traceback
from dataclasses import dataclass, field

import bpy
import numpy as np

from .. import solver
from ..solver.solves.escape import escape_steps
from ..solver.formats.lightmap import bake_lightmap, coverage
from ..solver.mesh import DEGENERATE_REL, Mesh, triangle_geometry
from ..solver.stats import summary
from . import results, scene_io
from .colour import scale_range

TICK_S = 0.03          # seconds of solver work per timer tick (at least one chunk)
TIMER_S = 0.01         # timer interval
SOLVE_SHARE = 0.97     # of the progress bar for the solver; the lightmaps get the rest
ESCAPE_SHARE = 0.2     # of the progress bar for the escape efficiency, when it is computed


@dataclass
class ReceiverInput:
    name: str
    patches: solver.Patches        # world space, metres; values are computed at their centroids
    on_own_mesh: bool              # the patches are the mesh's own faces: results go on obj.data
    topology: tuple                # (vertices, polygons, loops) the results are indexed by
    patch_polygon: np.ndarray      # (P,) the evaluated mesh's polygon each patch lies in
    patch_vertices: np.ndarray     # (P, 3) evaluated vertex indices of the parent triangle
    local_from_world: np.ndarray   # (4, 4) world metres -> the receiver's local Blender units
    file_stem: str = ""


@dataclass
class Inputs:
    emitter_name: str
    emitter: Mesh
    flux: dict                     # {"flux_lm": F} or {"flux_w": F}
    unit: str                      # "LUX" or "W_M2"
    occluders: list
    occluder_names: list
    receivers: list
    method: str
    resolution: int | None
    emitter_patch_size_m: float | None
    escape_resolution: int | None  # None: no escape efficiency
    escape_samples: int            # receivers spread over the lamp for it; 0: one per patch
    colour: dict                   # scale_mode, scale_min, scale_max, scale_type, colour_map
    out_dir: str | None            # None: write no files
    lightmap_size: int
    warnings: list = field(default_factory=list)


@dataclass
class ReceiverOutcome:
    values: np.ndarray             # (P,) at the patch centroids, in the unit
    stats: dict                    # min, mean, max, u0 (area-weighted)
    lightmap: np.ndarray | None    # (H, W) float32, row 0 at the top; None without a UV map
    covered: np.ndarray | None     # (H, W) bool: texels inside a patch (the rest is padding)


@dataclass
class Outcome:
    irradiance: solver.IrradianceResult
    receivers: list
    escape: object                 # solver.EscapeResult or None
    scale: tuple                   # (low, high) of the colour scale
    seconds: float


# --- gather ----------------------------------------------------------------------------------

def role_objects(scene):
    """(emitters, receivers, occluders): the scene's objects by role. Result copies are outputs
    and never take part."""
    by_role = {"EMITTER": [], "RECEIVER": [], "OCCLUDER": []}
    for ob in scene.objects:
        hx = ob.hemilux
        if hx.result_of is None and hx.role in by_role:
            by_role[hx.role].append(ob)
    key = lambda ob: ob.name  # noqa: E731  (stable order: CSV files and tests rely on it)
    return tuple(sorted(by_role[r], key=key) for r in ("EMITTER", "RECEIVER", "OCCLUDER"))


def output_dir(scene) -> str:
    """The output folder as an absolute path; '//' is the .blend's folder, or a temporary folder
    while the file is unsaved."""
    path = scene.hemilux.output_folder or "//hemilux/"
    if path.startswith("//") and not bpy.data.filepath:
        return os.path.join(tempfile.gettempdir(), "hemilux", path[2:])
    return os.path.normpath(bpy.path.abspath(path))


def _usable(corners: np.ndarray) -> np.ndarray:
    """Triangles with a finite, non-zero area (the solver's own criterion, see solver/mesh.py)."""
    _, _, area = triangle_geometry(corners)
    longest2 = np.max([((corners[:, (k + 1) % 3] - corners[:, k]) ** 2).sum(-1) for k in range(3)], 0)
    with np.errstate(invalid="ignore"):
        return np.isfinite(corners).all((1, 2)) & (2 * area > DEGENERATE_REL * longest2)


def _receiver_input(ob, depsgraph, m_per_unit) -> ReceiverInput:
    g = scene_io.read_geometry(ob, depsgraph, m_per_unit)
    keep = _usable(g.vertices[g.triangles])
    if not keep.any():
        raise solver.SolverError(f"{ob.name}: no face with a non-zero area")
    uv = g.uv[keep] if g.uv is not None else None
    mesh = Mesh(g.vertices, g.triangles[keep], uv, ob.name)
    size = ob.hemilux.patch_size * m_per_unit
    patches = solver.make_patches(mesh, size if size > 0 else None)
    tri = np.nonzero(keep)[0][patches.parent]          # evaluated loop triangle of each patch
    on_own = (ob.type == "MESH" and g.triangles_only and bool(keep.all())
              and len(patches) == len(g.triangles)
              and g.topology == scene_io.mesh_topology(ob.data))
    return ReceiverInput(ob.name, patches, on_own, g.topology, g.tri_polygon[tri], g.triangles[tri],
                         g.local_from_world)


def _solid(ob, depsgraph, m_per_unit, warnings) -> Mesh:
    g = scene_io.read_geometry(ob, depsgraph, m_per_unit)
    mesh, report = solver.mesh_from_arrays(g.vertices, g.triangles, name=ob.name)
    if report.changed:
        warnings.append(f"{ob.name}: {report}")
    return mesh


def _file_stems(names) -> list:
    stems, seen = [], set()
    for name in names:
        stem = bpy.path.clean_name(name) or "receiver"
        base, k = stem, 1
        while stem.lower() in seen:
            k += 1
            stem = f"{base}_{k}"
        seen.add(stem.lower())
        stems.append(stem)
    return stems


def gather(context) -> Inputs:
    """Read and check everything the computation needs; raises SolverError with a message fit
    for the user. Changes nothing."""
    scene = context.scene
    s = scene.hemilux
    emitters, receivers, occluders = role_objects(scene)
    if not emitters:
        raise solver.SolverError("no object has the role Emitter: select the receivers, then the "
                                 "lamp last, and use Set Roles from Selection")
    if len(emitters) > 1:
        raise solver.SolverError(f"{len(emitters)} objects have the role Emitter "
                                 f"({', '.join(o.name for o in emitters)}): keep one")
    if not receivers:
        raise solver.SolverError("no object has the role Receiver")
    for ob in (*emitters, *receivers, *occluders):
        if ob.mode != "OBJECT":
            raise solver.SolverError(f"{ob.name} is in {ob.mode.replace('_', ' ').title()} Mode: "
                                     f"return to Object Mode first")
    lamp = emitters[0]
    hx = lamp.hemilux
    if hx.flux <= 0:
        raise solver.SolverError(f"{lamp.name}: the lamp's flux must be positive")
    if (hx.flux_unit == "LM") != (s.unit == "LUX"):
        want, have = ("lumens", "watts") if s.unit == "LUX" else ("watts", "lumens")
        raise solver.SolverError(
            f"{lamp.name}: the flux is in {have} but the unit asks for {want} (there is no fixed "
            f"conversion between lm and W): change the flux unit or the result unit")

    if s.scale_mode == "FIXED":  # check now rather than after the computation
        scale_range((), "FIXED", s.scale_min, s.scale_max, s.scale_type)

    depsgraph = context.evaluated_depsgraph_get()
    m = scene_io.metres_per_unit(scene)
    warnings = []
    emitter = _solid(lamp, depsgraph, m, warnings)
    if solver.orientation(emitter) == "inward":
        warnings.append(f"{lamp.name}: its normals point inward, so it emits into itself; "
                        f"recalculate them outside (Edit Mode, Mesh > Normals)")
    occ = [_solid(ob, depsgraph, m, warnings) for ob in occluders]
    recs = [_receiver_input(ob, depsgraph, m) for ob in receivers]
    for rec, stem in zip(recs, _file_stems([r.name for r in recs])):
        rec.file_stem = stem
    return Inputs(
        emitter_name=lamp.name, emitter=emitter,
        flux={"flux_lm" if hx.flux_unit == "LM" else "flux_w": float(hx.flux)},
        unit=s.unit, occluders=occ, occluder_names=[o.name for o in occluders], receivers=recs,
        method=s.method, resolution=s.resolution or None,
        emitter_patch_size_m=hx.emitter_patch_size * m if hx.emitter_patch_size > 0 else None,
        escape_resolution=s.escape_resolution if s.compute_escape else None,
        escape_samples=s.escape_samples,
        colour={k: getattr(s, k) for k in ("scale_mode", "scale_min", "scale_max", "scale_type",
                                           "colour_map")},
        out_dir=output_dir(scene) if s.write_files else None,
        lightmap_size=s.lightmap_size, warnings=warnings)


# --- solve -----------------------------------------------------------------------------------

def _stepped(steps, start: float, span: float, what: str):
    """Re-yield a solver generator's (done, total) as (fraction, status); return its result."""
    while True:
        try:
            done, total = next(steps)
        except StopIteration as stop:
            return stop.value
        yield start + span * done / total, f"{what}: {done} of {total}"


def solve(inp: Inputs):
    """Generator: yields (fraction done, status text); returns the Outcome. numpy only."""
    t0 = time.perf_counter()
    points = np.concatenate([r.patches.centroids for r in inp.receivers])
    normals = np.concatenate([r.patches.normals for r in inp.receivers])
    share = SOLVE_SHARE - (ESCAPE_SHARE if inp.escape_resolution else 0.0)
    yield 0.0, f"Illuminance at {len(points)} points"
    irr = yield from _stepped(solver.irradiance_steps(
        inp.emitter, points, normals, **inp.flux, occluders=inp.occluders, method=inp.method,
        resolution=inp.resolution, emitter_patch_size_m=inp.emitter_patch_size_m),
        0.0, share, "Illuminance, points")
    escape = None
    if inp.escape_resolution:
        yield share, "Escape efficiency of the lamp"
        escape = yield from _stepped(escape_steps(
            inp.emitter, method="hemicube", resolution=inp.escape_resolution,
            patch_size_m=inp.emitter_patch_size_m, max_samples=inp.escape_samples or None),
            share, ESCAPE_SHARE, "Escape efficiency, samples")
        share += ESCAPE_SHARE

    outs, start = [], 0
    for k, rec in enumerate(inp.receivers):
        yield share + (1 - share) * k / len(inp.receivers), f"Lightmap of {rec.name}"
        p = rec.patches
        values = irr.irradiance[start:start + len(p)]
        start += len(p)
        lightmap = covered = None
        if p.uv is not None and inp.out_dir is not None:
            size = inp.lightmap_size
            lightmap = bake_lightmap(p.uv, values, size, size)
            covered = coverage(p.uv, size, size) >= 0
        outs.append(ReceiverOutcome(values, summary(values, p.areas), lightmap, covered))

    c = inp.colour
    scale = scale_range(irr.irradiance, c["scale_mode"], c["scale_min"], c["scale_max"], c["scale_type"])
    yield 1.0, "Writing results"
    return Outcome(irr, outs, escape, scale, time.perf_counter() - t0)


class Job:
    """One computation, stepped: the modal operator runs it a tick at a time, execute() at once.
    Until apply(), nothing in the scene has changed: cancel() just drops the work."""

    def __init__(self, context):
        self.inputs = gather(context)
        self._steps = solve(self.inputs)
        self.progress, self.status = 0.0, "Starting"
        self.outcome = None

    def step(self, seconds: float = float("inf")) -> bool:
        """Work for about `seconds` (at least one chunk); True when the computation is done."""
        end = time.perf_counter() + seconds
        try:
            while True:
                self.progress, self.status = next(self._steps)
                if time.perf_counter() >= end:
                    return False
        except StopIteration as stop:
            self.outcome = stop.value
            return True

    def apply(self, context) -> None:
        results.apply(context, self.inputs, self.outcome)

    def cancel(self) -> None:
        self._steps.close()


def compute(context) -> tuple[Inputs, Outcome]:
    """The whole computation, synchronously: what execute() and the command line run."""
    job = Job(context)
    job.step()
    job.apply(context)
    return job.inputs, job.outcome


def summary_text(inp: Inputs, out: Outcome) -> str:
    unit = "lux" if inp.unit == "LUX" else "W/m2"
    text = (f"{len(inp.receivers)} receiver(s), {sum(len(r.values) for r in out.receivers)} points, "
            f"{out.irradiance.method}, {out.seconds:.1f} s; mean "
            + ", ".join(f"{r.name} {o.stats['mean']:.4g} {unit}" for r, o in zip(inp.receivers, out.receivers)))
    if out.escape is not None:
        text += f"; escape efficiency {out.escape.escape_fraction:.1%}"
    return text


# --- operators -------------------------------------------------------------------------------

def _redraw(context):
    wm = context.window_manager
    for window in wm.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()


def _report_error(op, ex: Exception) -> None:
    if isinstance(ex, solver.SolverError):
        op.report({"ERROR"}, str(ex))
    else:  # a bug: the traceback goes to the console, the message to the user
        traceback.print_exc()
        op.report({"ERROR"}, f"hemilux failed: {type(ex).__name__}: {ex}")


class HEMILUX_OT_set_roles(bpy.types.Operator):
    """The active object becomes the lamp, the other selected objects receive.
    Other objects lose the roles Emitter and Receiver; occluders stay"""

    bl_idname = "hemilux.set_roles"
    bl_label = "Set Roles from Selection"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        ob = context.active_object
        if ob is None or ob.type not in scene_io.MESH_LIKE or not ob.select_get():
            cls.poll_message_set("Select the receivers, then the lamp last (the active object)")
            return False
        return True

    def execute(self, context):
        lamp = context.active_object
        chosen = [ob for ob in context.selected_objects
                  if ob != lamp and ob.type in scene_io.MESH_LIKE and ob.hemilux.result_of is None]
        for ob in context.scene.objects:
            if ob.hemilux.role in {"EMITTER", "RECEIVER"} and ob != lamp and ob not in chosen:
                ob.hemilux.role = "NONE"
        lamp.hemilux.role = "EMITTER"
        for ob in chosen:
            ob.hemilux.role = "RECEIVER"
        self.report({"INFO"}, f"Lamp: {lamp.name}; receivers: "
                              f"{', '.join(o.name for o in chosen) or 'none (select some)'}")
        return {"FINISHED"}


class HEMILUX_OT_compute(bpy.types.Operator):
    """Compute the illuminance the lamp casts on the receivers (Esc cancels)"""

    bl_idname = "hemilux.compute"
    bl_label = "Compute Illuminance"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if context.window_manager.hemilux.running:
            cls.poll_message_set("A computation is running")
            return False
        return context.scene is not None

    def execute(self, context):
        try:
            inp, out = compute(context)
        except Exception as ex:  # noqa: BLE001  (reported, nothing was changed)
            _report_error(self, ex)
            return {"CANCELLED"}
        self._report_done(inp, out)
        return {"FINISHED"}

    def _report_done(self, inp, out):
        for w in inp.warnings:
            self.report({"WARNING"}, w)
        self.report({"INFO"}, summary_text(inp, out))

    # -- interactive: modal, stepped from a timer
    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        try:
            self._job = Job(context)
        except Exception as ex:  # noqa: BLE001
            _report_error(self, ex)
            return {"CANCELLED"}
        wm = context.window_manager
        rt = wm.hemilux
        rt.running, rt.cancel_requested, rt.progress, rt.status = True, False, 0.0, "Starting"
        self._timer = wm.event_timer_add(TIMER_S, window=context.window)
        wm.modal_handler_add(self)
        wm.progress_begin(0, 100)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        rt = context.window_manager.hemilux
        if event.type == "ESC" or rt.cancel_requested:
            self._finish(context)
            self.report({"INFO"}, "Illuminance: cancelled, nothing changed")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}  # the viewport stays interactive
        job = self._job
        try:
            done = job.step(TICK_S)
            if done:
                self._finish(context)
                job.apply(context)
        except Exception as ex:  # noqa: BLE001  (nothing was changed)
            self._finish(context)
            _report_error(self, ex)
            return {"CANCELLED"}
        if done:
            self._report_done(job.inputs, job.outcome)
            return {"FINISHED"}
        rt.progress, rt.status = job.progress, job.status
        context.window_manager.progress_update(100 * job.progress)
        if context.workspace is not None:
            context.workspace.status_text_set(f"hemilux: {job.status} ({job.progress:.0%}), Esc to cancel")
        _redraw(context)
        return {"RUNNING_MODAL"}

    def _finish(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
            wm.progress_end()
        self._job.cancel()
        rt = wm.hemilux
        rt.running, rt.cancel_requested, rt.progress, rt.status = False, False, 0.0, ""
        if context.workspace is not None:
            context.workspace.status_text_set(None)
        _redraw(context)

    def cancel(self, context):  # Blender ends the modal operator (a file is loaded, the window closes)
        self._finish(context)


class HEMILUX_OT_cancel(bpy.types.Operator):
    """Stop the running computation; the scene stays as it was"""

    bl_idname = "hemilux.cancel"
    bl_label = "Cancel"

    @classmethod
    def poll(cls, context):
        return context.window_manager.hemilux.running

    def execute(self, context):
        context.window_manager.hemilux.cancel_requested = True
        return {"FINISHED"}


class HEMILUX_OT_recolour(bpy.types.Operator):
    """Colour the last results again with the current colour scale and colour map"""

    bl_idname = "hemilux.recolour"
    bl_label = "Apply Colour Scale"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return context.scene is not None and context.scene.hemilux.results.valid

    def execute(self, context):
        try:
            results.recolour(context.scene)
        except solver.SolverError as ex:
            self.report({"ERROR"}, str(ex))
            return {"CANCELLED"}
        return {"FINISHED"}


class HEMILUX_OT_show_colours(bpy.types.Operator):
    """Show the false colour in this 3D View (Solid shading, colour from the attribute)"""

    bl_idname = "hemilux.show_colours"
    bl_label = "Show False Colour"

    @classmethod
    def poll(cls, context):
        return context.space_data is not None and context.space_data.type == "VIEW_3D"

    def execute(self, context):
        shading = context.space_data.shading
        shading.type = "SOLID"
        shading.color_type = "VERTEX"  # labelled "Attribute": the active colour attribute
        return {"FINISHED"}


@bpy.app.handlers.persistent
def _reset_runtime(*_args):
    """A file was loaded: no computation survives that (Blender ended the modal operator)."""
    for wm in bpy.data.window_managers:
        wm.hemilux.running = False


CLASSES = (HEMILUX_OT_set_roles, HEMILUX_OT_compute, HEMILUX_OT_cancel, HEMILUX_OT_recolour,
           HEMILUX_OT_show_colours)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.app.handlers.load_post.append(_reset_runtime)


def unregister():
    if _reset_runtime in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_reset_runtime)
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
