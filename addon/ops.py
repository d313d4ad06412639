"""Operators, and the computation they run.

A computation (a Job) has three phases, so that Cancel or an error leaves the scene as it was:

    gather(context)  -> Inputs     read the scene (bpy -> numpy), check everything, change nothing
    solve(inputs)    -> Outcome    a generator: the solver in chunks, the escape efficiency, the
                                   lightmaps; numpy only, yields (fraction, status) as it goes.
                                   One lamp, no grid, Interreflections off: the direct solver
                                   (solver.api.irradiance_steps in this process, with auto's far-
                                   field decision and the tolerance); otherwise the scene radiosity
                                   (solver.api.scene_steps: several lamps, grids, every surface
                                   blocking and reflecting, the energy balance)
    results.apply()                write the files, then the attributes and result copies

The panel's button steps the Job from a modal timer, about TICK_S of work per tick, so Blender
stays responsive; `execute()` (scripts, the command line, background mode) runs it at once.
"""
from __future__ import annotations

import importlib.util
import os
import tempfile
import time
import traceback
from dataclasses import dataclass, field

import bpy
import numpy as np

from .. import solver
from ..solver import api
from ..solver.formats.lightmap import bake_lightmap, coverage
from ..solver.core.mesh import Mesh
from ..solver.core.stats import summary
from . import results, scene_io
from ..solver.solves.glare import CATALOGUE_SPACING
from .colour import scale_range

TICK_S = 0.03          # seconds of solver work per timer tick (at least one chunk)
TIMER_S = 0.01         # timer interval
SOLVE_SHARE = 0.97     # of the progress bar for the solver; the lightmaps get the rest
ESCAPE_SHARE = 0.2     # of the progress bar for the escape efficiency, when it is computed


@dataclass
class EmitterInput:
    name: str
    mesh: Mesh
    flux: dict                     # {"flux_lm": F} or {"flux_w": F}
    reflectance: float
    patch_size_m: float | None
    optics: dict = field(default_factory=dict)  # its material beyond reflectance (scene_io.optics_keys_of)


@dataclass
class Inputs:
    emitters: list                 # EmitterInput, by name
    unit: str                      # "LUX" or "W_M2"
    occluders: list
    occluder_names: list
    occluder_reflectances: list
    receivers: list                # scene_io.ReceiverInput
    grids: list                    # scene_io.GridInput
    scene_solve: bool              # several emitters, grids or interreflections: solver.scene_steps
    interreflections: bool
    method: str
    resolution: int | None
    tolerance: float
    escape_resolution: int | None  # None: no escape efficiency (direct solve only)
    escape_samples: int            # receivers spread over the lamp for it; 0: one per patch
    colour: dict                   # scale_mode, scale_min, scale_max, scale_type, colour_map
    out_dir: str | None            # None: write no files
    lightmap_size: int
    warnings: list = field(default_factory=list)
    picture_size: int = 1200       # the long side of the plan views and value charts, pixels
    occluder_optics: list = field(default_factory=list)  # per occluder: scene_io.optics_keys_of

    # the first (in a direct solve: the only) emitter, as the files and summaries name it
    @property
    def emitter_name(self) -> str:
        return ", ".join(e.name for e in self.emitters)

    @property
    def emitter(self) -> Mesh:
        return self.emitters[0].mesh

    @property
    def flux(self) -> dict:
        return self.emitters[0].flux


@dataclass
class ReceiverOutcome:
    values: np.ndarray             # (P,) total at the patch centroids, in the unit
    stats: dict                    # min, mean, max, u0 (area-weighted)
    lightmap: np.ndarray | None    # (H, W) float32, row 0 at the top; None without a UV map
    covered: np.ndarray | None     # (H, W) bool: texels inside a patch (the rest is padding)
    direct: np.ndarray = None      # (P,) direct part (= values in a direct solve)
    indirect: np.ndarray = None    # (P,) interreflected part (zeros in a direct solve)


@dataclass
class Outcome:
    irradiance: object             # solver.IrradianceResult (direct solve) or None
    receivers: list
    escape: object                 # solver.EscapeResult or None
    scale: tuple                   # (low, high) of the colour scale
    seconds: float
    method: str = ""
    resolution: int | None = None
    decisions: dict = field(default_factory=dict)
    error_estimate: dict = field(default_factory=dict)
    scene: object = None           # solver.SceneResult (scene solve) or None
    object_names: dict = field(default_factory=dict)  # the solver's object names -> Blender's
    grids: list = field(default_factory=list)   # ReceiverOutcome per grid (no lightmap)


# --- gather ----------------------------------------------------------------------------------

def role_objects(scene, with_grids=False):
    """(emitters, receivers, occluders[, grids]): the scene's objects by role. Result copies are
    outputs and never take part."""
    by_role = {"EMITTER": [], "RECEIVER": [], "OCCLUDER": [], "GRID": []}
    for ob in scene.objects:
        hx = ob.hemilux
        if hx.result_of is None and hx.role in by_role:
            by_role[hx.role].append(ob)
    key = lambda ob: ob.name  # noqa: E731  (stable order: CSV files and tests rely on it)
    roles = ("EMITTER", "RECEIVER", "OCCLUDER", "GRID") if with_grids else ("EMITTER", "RECEIVER", "OCCLUDER")
    return tuple(sorted(by_role[r], key=key) for r in roles)


def output_dir(scene) -> str:
    """The output folder as an absolute path; '//' is the .blend's folder, or a temporary folder
    while the file is unsaved."""
    path = scene.hemilux.output_folder or "//hemilux/"
    if path.startswith("//") and not bpy.data.filepath:
        return os.path.join(tempfile.gettempdir(), "hemilux", path[2:])
    return os.path.normpath(bpy.path.abspath(path))


def _file_stems(names) -> list:
    stems, seen = [], set()
    for name in names:
        stem = bpy.path.clean_name(name) or "receiver"
        base, k = stem, 1
        while stem.lower() in seen or stem.lower() == "summary":
            k += 1
            stem = f"{base}_{k}"
        seen.add(stem.lower())
        stems.append(stem)
    return stems


def _emitter_input(ob, depsgraph, m, unit, warnings) -> EmitterInput:
    hx = ob.hemilux
    if hx.flux <= 0:
        raise solver.SolverError(f"{ob.name}: the lamp's flux must be positive")
    if (hx.flux_unit == "LM") != (unit == "LUX"):
        want, have = ("lumens", "watts") if unit == "LUX" else ("watts", "lumens")
        raise solver.SolverError(
            f"{ob.name}: the flux is in {have} but the unit asks for {want} (there is no fixed "
            f"conversion between lm and W): change the flux unit or the result unit")
    mesh = scene_io.solid(ob, depsgraph, m, warnings)
    if solver.orientation(mesh) == "inward":
        warnings.append(f"{ob.name}: its normals point inward, so it emits into itself; "
                        f"recalculate them outside (Edit Mode, Mesh > Normals)")
    return EmitterInput(ob.name, mesh, {"flux_lm" if hx.flux_unit == "LM" else "flux_w": float(hx.flux)},
                        scene_io.reflectance_of(ob),
                        hx.emitter_patch_size * m if hx.emitter_patch_size > 0 else None, scene_io.optics_keys_of(ob))


def gather(context) -> Inputs:
    """Read and check everything the computation needs; raises SolverError with a message fit
    for the user. Changes nothing."""
    scene = context.scene
    s = scene.hemilux
    emitters, receivers, occluders, grids = role_objects(scene, with_grids=True)
    if not emitters:
        raise solver.SolverError("no object has the role Emitter: select the receivers, then the "
                                 "lamp last, and use Set Roles from Selection")
    if not receivers and not grids:
        raise solver.SolverError("no object has the role Receiver (or Grid)")
    for ob in (*emitters, *receivers, *occluders, *grids):
        if ob.mode != "OBJECT":
            raise solver.SolverError(f"{ob.name} is in {ob.mode.replace('_', ' ').title()} Mode: "
                                     f"return to Object Mode first")
    if s.scale_mode == "FIXED":  # check now rather than after the computation
        scale_range((), "FIXED", s.scale_min, s.scale_max, s.scale_type)

    depsgraph = context.evaluated_depsgraph_get()
    m = scene_io.metres_per_unit(scene)
    warnings = []
    ems = [_emitter_input(ob, depsgraph, m, s.unit, warnings) for ob in emitters]
    occ = [scene_io.solid(ob, depsgraph, m, warnings) for ob in occluders]
    recs = [scene_io.receiver_input(ob, depsgraph, m) for ob in receivers]
    grd = [scene_io.grid_input(ob, depsgraph, m) for ob in grids]
    if s.interreflections:  # say where a reflectance is only a stand-in
        for ob in (*emitters, *receivers, *occluders):
            scene_io.reflectance_of(ob, warnings)
    for item, stem in zip(recs + grd, _file_stems([r.name for r in recs + grd])):
        item.file_stem = stem
    occ_optics = [scene_io.optics_keys_of(o) for o in occluders]
    # mirrors, covers (a lamp's own too): the scene solve's luminaires
    optics = any(occ_optics) or any(r.optics for r in recs) or any(e.optics for e in ems)
    scene_solve = len(ems) > 1 or bool(grd) or bool(s.interreflections) or optics
    return Inputs(
        emitters=ems, unit=s.unit, occluders=occ, occluder_names=[o.name for o in occluders],
        occluder_reflectances=[scene_io.reflectance_of(o) for o in occluders],
        receivers=recs, grids=grd, scene_solve=scene_solve, interreflections=bool(s.interreflections),
        method=s.method, resolution=s.resolution or None, tolerance=float(s.tolerance),
        escape_resolution=s.escape_resolution if s.compute_escape and not scene_solve else None,
        escape_samples=s.escape_samples,
        colour={k: getattr(s, k) for k in ("scale_mode", "scale_min", "scale_max", "scale_type",
                                           "colour_map")},
        out_dir=output_dir(scene) if s.write_files else None,
        lightmap_size=s.lightmap_size, warnings=warnings, picture_size=s.picture_size,
        occluder_optics=occ_optics)


def solver_scene(inp: Inputs):
    """The solver's Scene for these inputs (objects named by their file stems, which the solver's
    name rule accepts), and the names in the order of scene.objects."""
    objs, names = [], []
    stems = _file_stems([e.name for e in inp.emitters] + [r.name for r in inp.receivers]
                        + inp.occluder_names + [g.name for g in inp.grids])
    it = iter(stems)
    for e in inp.emitters:
        objs.append(solver.SceneObject(next(it), e.mesh, "emitter", **e.flux, reflectance=e.reflectance,
                                       patch_size_m=e.patch_size_m, **e.optics))
        names.append(e.name)
    for r in inp.receivers:
        objs.append(solver.SceneObject(next(it), r.mesh, "receiver", reflectance=r.reflectance,
                                       patch_size_m=r.patch_size_m, **r.optics))
        names.append(r.name)
    optics = inp.occluder_optics or [{}] * len(inp.occluders)
    for mesh, name, rho, keys in zip(inp.occluders, inp.occluder_names, inp.occluder_reflectances, optics):
        objs.append(solver.SceneObject(next(it), mesh, "occluder", reflectance=rho, **keys))
        names.append(name)
    grids = [solver.Grid(next(it), g.points, g.normals) for g in inp.grids]
    return solver.Scene(objs, grids), names


def solve_settings(inp: Inputs):
    # the panel's tolerance is the direct stage's target error (SolveSettings.accuracy); with a
    # resolution set by hand it is only estimated
    return solver.SolveSettings(method=inp.method, resolution=inp.resolution,
                                indirect=inp.interreflections, accuracy=inp.tolerance)


# --- solve -----------------------------------------------------------------------------------

def _stepped(steps, start: float, span: float, what: str):
    """Re-yield an API generator's (stage, done, total) as (fraction, status); return its result."""
    while True:
        try:
            _, done, total = next(steps)
        except StopIteration as stop:
            return stop.value
        yield start + span * done / max(total, 1), f"{what}: {done} of {total}"


# the progress bar's share of each stage of a scene solve (solver/solves/radiosity.py)
SCENE_STAGES = {"direct": (0.0, 0.4), "lamp balance": (0.4, 0.1),
                "form factors": (0.5, 0.2), "iteration": (0.7, 0.1), "final gather": (0.8, 0.05),
                "bright gather": (0.85, 0.13)}


def _scene_stepped(steps):
    """Re-yield scene_steps' (stage, done, total) as (fraction, status); return its result."""
    fraction = 0.0
    while True:
        try:
            stage, done, total = next(steps)
        except StopIteration as stop:
            return stop.value
        key = "iteration" if stage.startswith("iteration") else stage
        start, span = SCENE_STAGES.get(key, (fraction, 0.0))  # a stage unknown here: stay put
        if key == "iteration":
            text = f"Interreflections: iteration {done} (at most {total})"
        else:
            text = f"{stage.capitalize()}: {done} of {total}"
        fraction = start + span * min(done / max(total, 1), 1.0)
        yield fraction, text


def _outcomes(inp, items, parts, share):
    """ReceiverOutcome per receiver from (total, direct, indirect) per receiver, with lightmaps."""
    outs = []
    for k, (rec, (values, direct, indirect)) in enumerate(zip(items, parts)):
        yield share + (1 - share) * k / max(len(items), 1), f"Lightmap of {rec.name}"
        p = rec.patches
        lightmap = covered = None
        if p.uv is not None and inp.out_dir is not None:
            size = inp.lightmap_size
            lightmap = bake_lightmap(p.uv, values, size, size)
            covered = coverage(p.uv, size, size) >= 0
        outs.append(ReceiverOutcome(values, summary(values, p.areas), lightmap, covered, direct, indirect))
    return outs


def _solve_direct(inp: Inputs):
    points = np.concatenate([r.patches.centroids for r in inp.receivers])
    normals = np.concatenate([r.patches.normals for r in inp.receivers])
    share = SOLVE_SHARE - (ESCAPE_SHARE if inp.escape_resolution else 0.0)
    e = inp.emitters[0]
    # the tolerance steers auto (and focused / hemicube without a resolution); a resolution set
    # by hand is used as is, without the pilot an estimate would cost
    tol = inp.tolerance if inp.resolution is None and inp.method in ("auto", "focused", "hemicube") else None
    yield 0.0, f"Illuminance at {len(points)} points"
    # auto may serve the far receivers from the lamp's own intensity table (decisions far_field)
    run = yield from _stepped(api.irradiance_steps(
        emitter=e.mesh, receivers=api.points_receivers(points_m=points, normals=normals), **e.flux,
        occluders=inp.occluders, method=inp.method, resolution=inp.resolution,
        emitter_patch_size_m=e.patch_size_m, tolerance=tol), 0.0, share, "Illuminance, points")
    irr = run.result
    escape = None
    if inp.escape_resolution:
        yield share, "Escape efficiency of the lamp"
        escape = (yield from _stepped(api.escape_steps(
            emitter=e.mesh, method="hemicube", resolution=inp.escape_resolution,
            patch_size_m=e.patch_size_m, max_samples=inp.escape_samples),
            share, ESCAPE_SHARE, "Escape efficiency, samples")).result
        share += ESCAPE_SHARE
    parts, start = [], 0
    for rec in inp.receivers:
        v = irr.irradiance[start:start + len(rec.patches)]
        start += len(rec.patches)
        parts.append((v, v, np.zeros_like(v)))
    outs = yield from _outcomes(inp, inp.receivers, parts, share)
    return dict(irradiance=irr, receivers=outs, escape=escape, method=irr.method,
                resolution=irr.resolution, decisions=dict(irr.decisions),
                error_estimate=dict(irr.error_estimate), all_values=irr.irradiance)


def _solve_scene(inp: Inputs):
    scene, names = solver_scene(inp)
    yield 0.0, f"Scene: {len(scene.objects)} objects, {len(scene.grids)} grid(s)"
    res = (yield from _scene_stepped(api.scene_steps(scene=scene, settings=solve_settings(inp)))).result
    parts = [(r.e, r.e_direct, r.e_indirect) for r in res.receivers]
    outs = yield from _outcomes(inp, inp.receivers, parts, SOLVE_SHARE)
    grids = [ReceiverOutcome(g.e, dict(g.stats), None, None, g.e_direct, g.e_indirect) for g in res.grids]
    methods = sorted({d.get("method", "") for d in res.decisions.get("emitters", {}).values()})
    method = "+".join(m for m in methods if m) or inp.method
    if inp.interreflections:
        method += " + radiosity"
    values = np.concatenate([o.values for o in outs + grids])
    return dict(scene=res, receivers=outs, grids=grids, method=method, resolution=inp.resolution,
                object_names={o.name: n for o, n in zip(scene.objects, names)},
                decisions=dict(res.decisions), all_values=values,
                error_estimate=dict(res.error_estimate, method=res.error_estimate.get("how", "")))


def solve(inp: Inputs):
    """Generator: yields (fraction done, status text); returns the Outcome. numpy only."""
    t0 = time.perf_counter()
    parts = yield from (_solve_scene(inp) if inp.scene_solve else _solve_direct(inp))
    c = inp.colour
    scale = scale_range(parts.pop("all_values"), c["scale_mode"], c["scale_min"], c["scale_max"],
                        c["scale_type"])
    yield 1.0, "Writing results"
    return Outcome(irradiance=parts.pop("irradiance", None), escape=parts.pop("escape", None),
                   scale=scale, seconds=time.perf_counter() - t0, **parts)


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
            f"{out.method}, {out.seconds:.1f} s; mean "
            + ", ".join(f"{r.name} {o.stats['mean']:.4g} {unit}"
                        for r, o in zip(inp.receivers + inp.grids, out.receivers + out.grids)))
    if out.escape is not None:
        text += f"; escape efficiency {out.escape.escape_fraction:.1%}"
    if out.scene is not None:
        sc = out.scene
        text += (f"; emitted {sc.emitted_flux:.4g} {sc.flux_unit}, escaped {sc.escaped_flux:.4g}, "
                 f"{sc.iterations} iteration(s)")
        if results.shows_lor(sc):
            text += f"; light output ratio {sc.light_output_ratio:.1%}"
    if out.error_estimate.get("rms") is not None:
        text += f"; estimated error {out.error_estimate['rms']:.2%} RMS"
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


class _WhenIdle:
    """poll for the operators that compute: not while a computation is running."""

    @classmethod
    def poll(cls, context):
        if context.window_manager.hemilux.running:
            cls.poll_message_set("A computation is running")
            return False
        return context.scene is not None


class HEMILUX_OT_compute(_WhenIdle, bpy.types.Operator):
    """Compute the illuminance the lamp casts on the receivers (Esc cancels)"""

    bl_idname = "hemilux.compute"
    bl_label = "Compute Illuminance"
    bl_options = {"REGISTER", "UNDO"}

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


# --- photometry ------------------------------------------------------------------------------

def photometry_emitter(context):
    """The emitter to export: the active object when it is one, else the only emitter."""
    ob = context.active_object
    if ob is not None and ob.hemilux.role == "EMITTER" and ob.hemilux.result_of is None:
        return ob
    emitters = role_objects(context.scene)[0]
    if len(emitters) != 1:
        raise solver.SolverError("Export Photometry: make the emitter to export the active object"
                                 if emitters else "no object has the role Emitter")
    return emitters[0]


_MATPLOTLIB = []  # [importable?], found once per session


def datasheet_available() -> bool:
    """matplotlib can be imported (the datasheet's pages need it; Blender does not bundle it)."""
    if not _MATPLOTLIB:
        _MATPLOTLIB.append(importlib.util.find_spec("matplotlib") is not None)
    return _MATPLOTLIB[0]


DATASHEET_HOWTO = ("The datasheet PDF needs matplotlib, which Blender does not bundle: install it into "
                   "Blender's own Python (python -m pip install matplotlib, run with Blender's python "
                   "binary) and restart Blender. The UGR table (CSV) and the JSON are written without it")


def photometry_paths(base: str, datasheet: bool) -> dict:
    """The files Export Photometry writes next to each other: <lamp>.ies, .ldt, .json, the polar
    plot .png (with matplotlib), the UGR table <lamp>_ugr.csv and the datasheet
    <lamp>_datasheet.pdf with a PNG per page (asked for, with matplotlib)."""
    mpl = datasheet_available()
    return {"ies_path": base + ".ies", "ldt_path": base + ".ldt", "json_path": base + ".json",
            "png_path": base + ".png" if mpl else None, "ugr_path": base + "_ugr.csv",
            "pdf_path": base + "_datasheet.pdf" if datasheet else None}


def _lamp_datasheet(run, meshes, name, asked: bool, warnings):
    """The datasheet of the table (solver.api.photometry_datasheet), or None with a warning when
    it cannot be made and was not asked for (a table in W/sr, an uplight)."""
    try:
        return api.photometry_datasheet(run, emitter=meshes[0], name=name), None
    except solver.SolverError as ex:
        if asked:
            raise
        warnings.append(f"no datasheet or UGR table: {ex}")
        return None, f"not computed: {ex}"


def _luminaire_scene(lamp, others, meshes, flux):
    """The lamp and the objects around it (their reflectances and material keys) as a solver Scene."""
    stems = _file_stems([ob.name for ob in (lamp, *others)])
    objs = [solver.SceneObject(stems[0], meshes[0], "emitter", **flux, reflectance=scene_io.reflectance_of(lamp),
                               **scene_io.optics_keys_of(lamp))]
    objs += [solver.SceneObject(st, me, "occluder", reflectance=scene_io.reflectance_of(ob), **scene_io.optics_keys_of(ob))
             for st, me, ob in zip(stems[1:], meshes[1:], others)]
    return solver.Scene(objs, [])


def export_photometry(context, datasheet: bool = False) -> tuple:
    """The emitter's photometry (solver.api.photometry: the photometry command's table, without the
    photometric distance) with the occluders around it, world coordinates in metres (Type C in world
    axes: gamma 0 = -Z, C0 = +X, C90 = +Y), written as the command writes it (photometry_paths) into
    the output folder: IES, LDT (its direct ratios computed), JSON (with the datasheet's numbers),
    the UGR table CSV, the polar plot and, with datasheet=True, the datasheet PDF and PNGs (both
    need matplotlib). Stores the figures in the scene; returns (Photometry, files written,
    warnings)."""
    scene = context.scene
    s = scene.hemilux
    warnings = []
    lamp = photometry_emitter(context)
    occluders = role_objects(scene)[2]
    hx = lamp.hemilux
    if hx.flux <= 0:
        raise solver.SolverError(f"{lamp.name}: the lamp's flux must be positive")
    if datasheet and hx.flux_unit != "LM":
        raise solver.SolverError(f"{lamp.name}: the datasheet needs the lamp's flux in lumens")
    stems = _file_stems([ob.name for ob in (lamp, *occluders)])
    paths = photometry_paths(os.path.join(output_dir(scene), stems[0]), datasheet)
    if datasheet:  # before anything is computed: a message, never a traceback
        if not datasheet_available():
            raise solver.SolverError(DATASHEET_HOWTO)
        api.check_datasheet_output(paths["pdf_path"])
    if paths["png_path"] is None:
        warnings.append("no polar plot PNG: the matplotlib package is not installed in Blender's Python")
    depsgraph = context.evaluated_depsgraph_get()
    m = scene_io.metres_per_unit(scene)
    meshes = [scene_io.solid(ob, depsgraph, m, warnings) for ob in (lamp, *occluders)]
    if solver.orientation(meshes[0]) == "inward":
        raise solver.SolverError(f"{lamp.name}: its normals point inward, so it emits into itself; "
                                 f"recalculate them outside (Edit Mode, Mesh > Normals)")
    flux = {"flux_lm" if hx.flux_unit == "LM" else "flux_w": float(hx.flux)}
    table = dict(c_step_deg=float(s.photometry_c_step), gamma_step_deg=float(s.photometry_gamma_step),
                 resolution=s.photometry_resolution or None, tolerance=float(s.tolerance))
    optical = [ob for ob in (*occluders, *role_objects(scene)[1]) if scene_io.optics_keys_of(ob)]
    if optical or scene_io.optics_keys_of(lamp):  # mirrors or covers (the lamp's own too): the luminaire
        # optics (api.scene_photometry, as photometry --scene)
        occluders = [*occluders, *(ob for ob in optical if ob not in occluders)]
        meshes += [scene_io.solid(ob, depsgraph, m, warnings) for ob in occluders[len(meshes) - 1:]]
        run = api.scene_photometry(scene=_luminaire_scene(lamp, occluders, meshes, flux),
                                   settings=solver.SolveSettings(), **table)
    else:
        run = api.photometry(emitter=meshes[0], occluders=meshes[1:], **flux, **table, distance=False)
    stems = _file_stems([ob.name for ob in (lamp, *occluders)])
    ds, note = _lamp_datasheet(run, meshes, stems[0], datasheet, warnings)
    inputs = {"scene": None, "emitter": lamp.name, "occluders": [ob.name for ob in occluders], "unit": "m",
              "flux_lm": flux.get("flux_lm"), "flux_w": flux.get("flux_w"), "flip_normals": False,
              "requested_symmetry": "auto", "requested_method": "auto",
              "requested_resolution": table["resolution"], "tolerance": table["tolerance"],
              "ugr_spacing": CATALOGUE_SPACING}
    files = api.photometry_files(run, names=stems, ies_path=paths["ies_path"], ldt_path=paths["ldt_path"],
                                 png_path=paths["png_path"], json_path=paths["json_path"], inputs=inputs,
                                 datasheet=ds, datasheet_note=note)
    if ds is not None:
        files.update(api.datasheet_files(ds, pdf_path=paths["pdf_path"], ugr_path=paths["ugr_path"]))
    api.write_files(files)
    _store_photometry(s.photometry, lamp, run, ds, list(files))
    return run, list(files), warnings


def _store_photometry(p, lamp, run, ds, files) -> None:
    r = run.result
    p.valid, p.emitter = True, lamp.name
    p.efficiency, p.max_intensity = float(r.efficiency), float(r.max_intensity_cd)
    p.intensity_unit = "cd" if run.flux_unit == "lm" else "W/sr"
    p.beam_angle = -1.0 if r.beam_angle_deg is None else float(r.beam_angle_deg)
    row = None if ds is None else ds.ugr[[tuple(x) for x in ds.ugr_rooms].index((4.0, 8.0))]
    p.ugr_crosswise = -1.0 if row is None or row[0] is None else float(row[0])
    p.ugr_endwise = -1.0 if row is None or row[5] is None else float(row[5])
    p.files = ";".join(str(f) for f in files)


class HEMILUX_OT_export_photometry(_WhenIdle, bpy.types.Operator):
    """Write the emitter's intensity distribution (with the occluders around it) as IES, LDT, a
    polar plot PNG, JSON and its UGR table into the output folder (Type C in world axes: gamma 0 =
    -Z, C0 = +X); with Datasheet, also the luminaire datasheet (PDF and PNG, needs matplotlib)"""

    bl_idname = "hemilux.export_photometry"
    bl_label = "Export Photometry"
    bl_options = {"REGISTER", "UNDO"}

    datasheet: bpy.props.BoolProperty(
        name="Datasheet", default=False,
        description="Also write the luminaire datasheet (<lamp>_datasheet.pdf and a PNG per page: polar and "
                    "Cartesian curves, zonal flux, luminance, utilisation factors, UGR table); needs matplotlib")

    def execute(self, context):
        try:
            run, files, warnings = export_photometry(context, datasheet=self.datasheet)
        except Exception as ex:  # noqa: BLE001
            _report_error(self, ex)
            return {"CANCELLED"}
        for w in warnings:
            self.report({"WARNING"}, w)
        r = run.result
        beam = r.beam_angle_deg
        self.report({"INFO"}, f"Photometry: efficiency {r.efficiency:.1%}, maximum "
                              f"{r.max_intensity_cd:.4g}, beam angle "
                              f"{'undefined' if beam is None else f'{beam:.1f} deg'}; "
                              f"{len(files)} files in {os.path.dirname(files[0])}")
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


CLASSES = (HEMILUX_OT_set_roles, HEMILUX_OT_compute, HEMILUX_OT_cancel, HEMILUX_OT_export_photometry,
           HEMILUX_OT_recolour, HEMILUX_OT_show_colours)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.app.handlers.load_post.append(_reset_runtime)


def unregister():
    if _reset_runtime in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_reset_runtime)
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
