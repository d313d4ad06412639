"""Far-field photometry of an emitter (and its occluders): the Type C intensity table I(C, gamma).

I(d) = sum over the visible emitting surface of L x projected area, L = M / pi (Lambertian, M the
exitance; Ashdown 1993, near-field photometry), from one parallel z-buffered view per direction
(formfactors/ortho.py). The lamp shadows itself and the occluders shadow it; a triangle emits only
from its front side, as everywhere in the solver.

Type C convention (ANSI/IES LM-63 and LM-72 CCE, as Radiance's source.cal): in the lamp's own
coordinates, gamma = 0 toward -z (nadir), gamma = 180 toward +z (zenith); C = 0 toward +x,
C = 90 toward +y (counterclockwise seen from above):
    d = (sin g cos C, sin g sin C, -cos g).

The result always holds the full table (C = 0, dC, ..., 360 - dC; gamma = 0 ... 180); a symmetry
(detected or chosen) is applied by averaging the mirror images, so the writers may store only the
part the symmetry needs. Intensities are cd when flux_lm is given, W/sr with flux_w.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..accuracy.estimate import ErrorEstimate, exact, not_estimated
from ..accuracy.resolution import check_tolerance
from ..accuracy.search import Fit, Ladder, ladder_warning, richardson_step, search
from ..core.constants import (DEFAULT_C_STEP_DEG, DEFAULT_GAMMA_STEP_DEG, PHOTOMETRY_DEFAULT_RESOLUTION,
                              PHOTOMETRY_LADDER, PHOTOMETRY_METHODS, RESOLUTION_RANGE, RICHARDSON_K, SYMMETRIES)
from ..core.errors import Cancelled, SolverError
from ..core.mesh import Mesh, orientation, triangle_geometry
from ..core.scene import emitted_flux
from ..formfactors.context import build_context
from ..formfactors.ortho import visible_radiance_area
from .direct import IrradianceResult, compute_irradiance, exitance_of
# auto symmetry: accepted when every mirrored (or C-averaged) value differs from the computed one by
# at most this fraction of the maximum intensity. The pixel noise at the default resolution is
# 0.1 % RMS, 0.44 % max of I_max on the bundled lamps (bench/photometry.py, against 256); a 16-gon tube's facets
# alone make ~1 % of C dependence, which a rotationally symmetric lamp should not fail on.
SYMMETRY_TOL = 0.02


@dataclass
class PhotometryResult:
    c_angles_deg: np.ndarray       # (Nc,) 0, dC, ..., 360 - dC
    gamma_angles_deg: np.ndarray   # (Ng,) 0, dg, ..., 180
    intensity_cd: np.ndarray       # (Nc, Ng) cd with flux_lm, W/sr with flux_w
    unit: str                      # "cd" or "W/sr"
    flux_emitted: float            # lm or W leaving the emitter's surface (its given flux)
    flux_out: float                # integral of I over the sphere (quadrature: flux_integral)
    efficiency: float              # flux_out / flux_emitted
    max_intensity_cd: float
    max_direction_deg: tuple       # (C, gamma) of the maximum
    beam_angle_deg: float | None   # C0-C180 plane, 50 % of that plane's maximum; None if undefined
    c_step: float
    gamma_step: float
    symmetry: str                  # none, quadrant, bilateral, rotational
    photometric_centre: list       # [x, y, z] m: centre of the emitter's bounding box
    photometric_distance_m: float | None
    size_m: list                   # emitter bounding box [x (length), y (width), z (height)], m
    method: str = "zbuffer"          # zbuffer (orthographic views) or analytic
    resolution: int | None = PHOTOMETRY_DEFAULT_RESOLUTION  # None for analytic
    decisions: dict = field(default_factory=dict)
    seconds: float = 0.0
    # {rms, max (relative to I_max), method}: with a tolerance (choose_resolution); rms None otherwise
    error_estimate: dict = field(default_factory=lambda: {"rms": None, "max": None, "method": "not estimated"})


# ---------------------------------------------------------------------------------------------
# angles, quadrature, symmetry


def _count(step: float, span: float, name: str) -> int:
    if not (isinstance(step, (int, float, np.floating)) and math.isfinite(step) and step > 0):
        raise SolverError(f"{name} must be a positive number of degrees, got {step!r}")
    k = round(span / step)
    if k < 1 or abs(k * step - span) > 1e-6 * span:
        raise SolverError(f"{name} {step:g} must divide {span:g} degrees evenly")
    return int(k)


def check_steps(c_step_deg, gamma_step_deg, symmetry="auto") -> tuple[int, int]:
    """Numbers of C planes and gamma intervals; SolverError unless the steps divide 360 and 180
    degrees and a chosen symmetry's stored planes fall on the C grid."""
    if symmetry not in SYMMETRIES:
        raise SolverError(f"unknown symmetry {symmetry!r}; choose one of {', '.join(SYMMETRIES)}")
    nc = _count(c_step_deg, 360.0, "C step")
    ng = _count(gamma_step_deg, 180.0, "gamma step")
    if symmetry not in ("auto",) + allowed_symmetries(360.0 / nc):
        need = 90 if symmetry == "quadrant" else 180
        raise SolverError(f"symmetry {symmetry} needs a C step dividing {need} degrees, got {360.0 / nc:g}")
    return nc, ng


def type_c_direction(c_deg, gamma_deg) -> np.ndarray:
    """Unit vectors (..., 3) of Type C angles in the lamp frame (module docstring)."""
    c, g = np.radians(c_deg), np.radians(gamma_deg)
    return np.stack(np.broadcast_arrays(np.sin(g) * np.cos(c), np.sin(g) * np.sin(c), -np.cos(g)), -1)


def type_c_angles(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(C, gamma) in degrees of unit vectors (..., 3): gamma = acos(-d_z), C = atan2(d_y, d_x)."""
    g = np.degrees(np.arccos(np.clip(-d[..., 2], -1.0, 1.0)))
    c = np.degrees(np.arctan2(d[..., 1], d[..., 0])) % 360.0
    return c, g


def flux_integral(gamma_deg: np.ndarray, intensity: np.ndarray) -> float:
    """Integral of I over the sphere for a full periodic C grid (Nc, Ng), C evenly spaced.

    Phi = sum_C dC sum_i (I_i + I_i+1)/2 (cos g_i - cos g_i+1) (zonal lumens, IES LM-63 / CIE 84): I taken
    piecewise linear in cos(gamma) within a C plane, each plane weighted by its trapezoid share
    dC = 2 pi / Nc of the azimuth. Exact for I = a + b cos(gamma) (a sphere, a disk)."""
    cg = np.cos(np.radians(gamma_deg))
    band = 0.5 * (intensity[:, 1:] + intensity[:, :-1]) * (cg[:-1] - cg[1:])[None, :]
    return float(band.sum() * 2.0 * np.pi / intensity.shape[0])


def _mirror(table: np.ndarray, c_deg: np.ndarray, plane_deg: float) -> np.ndarray:
    """The table mirrored about the C = plane_deg plane: I'(C) = I(2 plane - C)."""
    step = c_deg[1] - c_deg[0] if len(c_deg) > 1 else 360.0
    src = np.rint(((2 * plane_deg - c_deg) % 360.0) / step).astype(np.int64) % len(c_deg)
    return table[src]


def symmetrise(table: np.ndarray, c_deg: np.ndarray, symmetry: str) -> np.ndarray:
    """The average of the table over the symmetry's mirror images (flux and symmetry preserved)."""
    if symmetry == "rotational":
        return np.repeat(table.mean(0, keepdims=True), len(c_deg), axis=0)
    if symmetry == "bilateral":  # about the C0-C180 plane
        return 0.5 * (table + _mirror(table, c_deg, 0.0))
    if symmetry == "quadrant":  # about C0-C180 and C90-C270
        a = 0.5 * (table + _mirror(table, c_deg, 0.0))
        return 0.5 * (a + _mirror(a, c_deg, 90.0))
    return table


def allowed_symmetries(c_step: float) -> tuple:
    """Symmetries a C step can be written with (the stored planes must fall on the grid)."""
    ok = ["none", "rotational"]
    if abs(180.0 / c_step - round(180.0 / c_step)) < 1e-9:
        ok.append("bilateral")
    if abs(90.0 / c_step - round(90.0 / c_step)) < 1e-9:
        ok.append("quadrant")
    return tuple(ok)


def detect_symmetry(table: np.ndarray, c_deg: np.ndarray, tol: float = SYMMETRY_TOL,
                    allowed=None) -> tuple[str, dict]:
    """The highest symmetry (rotational > quadrant > bilateral > none) whose symmetrised table is
    within tol x max(I) of the computed one everywhere. Returns it and the deviations found."""
    peak = float(table.max()) or 1.0
    if allowed is None:
        allowed = allowed_symmetries(c_deg[1] - c_deg[0] if len(c_deg) > 1 else 360.0)
    dev = {s: float(np.abs(symmetrise(table, c_deg, s) - table).max() / peak)
           for s in ("rotational", "quadrant", "bilateral")}
    for s in ("rotational", "quadrant", "bilateral"):
        if s in allowed and dev[s] <= tol:
            return s, dev
    return "none", dev


def beam_angle(c_deg: np.ndarray, gamma_deg: np.ndarray, table: np.ndarray) -> float | None:
    """Angle between the two directions around the maximum of the C0-C180 plane where the intensity
    falls to 50 % of that maximum (IES beam angle), linearly interpolated; None when the plane's
    intensity never falls that low on one side (e.g. a sphere)."""
    i0 = int(np.argmin(np.abs(c_deg - 0.0)))
    i180 = int(np.argmin(np.abs(c_deg - 180.0)))
    if abs(c_deg[i180] - 180.0) > 1e-9:
        return None
    # the plane as one closed curve: theta = -180 ... 180, theta = gamma on C0, -gamma on C180
    theta = np.concatenate([-gamma_deg[::-1], gamma_deg[1:]])
    prof = np.concatenate([table[i180][::-1], table[i0][1:]])
    peak = float(prof.max())
    if peak <= 0:
        return None
    k = int(np.argmax(prof))
    half = 0.5 * peak
    edges = []
    for step in (1, -1):
        j = k
        while 0 <= j + step < len(prof) and prof[j + step] >= half:
            j += step
        if not 0 <= j + step < len(prof):
            return None
        a, b = prof[j], prof[j + step]
        t = (a - half) / (a - b)
        edges.append(theta[j] + t * (theta[j + step] - theta[j]))
    return float(abs(edges[0] - edges[1]))


# ---------------------------------------------------------------------------------------------
# the table


def _directions(c_deg, gamma_deg, c_needed):
    """Unique directions to render: the poles once, every (C, gamma) of the needed C planes."""
    inner = gamma_deg[(gamma_deg > 0) & (gamma_deg < 180)]
    cc, gg = np.meshgrid(c_deg[c_needed], inner, indexing="ij")
    d = type_c_direction(cc, gg).reshape(-1, 3)
    return np.concatenate([type_c_direction(0.0, np.array([0.0, 180.0])), d]), len(inner)


def _expand(c_deg, gamma_deg, c_needed, values, n_inner, symmetry):
    """Full (Nc, Ng) table from the rendered directions, filling planes not rendered by symmetry."""
    nc = len(c_deg)
    table = np.zeros((nc, len(gamma_deg)))
    table[:, 0], table[:, -1] = values[0], values[1]
    inner = values[2:].reshape(len(c_needed), n_inner)
    have = np.zeros(nc, dtype=bool)
    table[c_needed, 1:-1] = inner
    have[c_needed] = True
    for plane in ((0.0,) if symmetry == "bilateral" else (0.0, 90.0) if symmetry == "quadrant" else ()):
        mirrored = _mirror(table, c_deg, plane)
        mh = _mirror(have[:, None], c_deg, plane)[:, 0]
        fill = ~have & mh
        table[fill] = mirrored[fill]
        have |= fill
    if not have.all():
        raise AssertionError("symmetry expansion left C planes empty")
    return table


# ---------------------------------------------------------------------------------------------
# the resolution a tolerance asks for (issue 11 item 1): accuracy/search.py's pilot and ladder on a
# spread sample of the table's directions, the error relative to I_max

PILOT_TOP = 64  # the first pilot's N
PILOT_ORDER = 1.5  # the extrapolation order (both ways) until two pilots measure it
PILOT_DIRECTIONS = 96  # table directions in the pilot (every k-th of those to be rendered)
PILOT_MAX_TOP = 256  # finer pilots cost more than they tell
TABLE_SEARCH = Ladder(PHOTOMETRY_LADDER, order_down=PILOT_ORDER, order_up=PILOT_ORDER, max_top=PILOT_MAX_TOP)
RELATIVE = (("relative_to", "I_max"),)  # the table's estimates are relative to its maximum


class TableResolution(NamedTuple):
    resolution: int
    error_estimate: dict  # {rms, max, method, relative_to}
    warnings: tuple  # one-line strings: the tolerance is out of the ladder's reach


def _pilot_dirs(dirs):
    return dirs[np.linspace(0, len(dirs) - 1, min(PILOT_DIRECTIONS, len(dirs))).astype(np.int64)]


def _pilot_fit(ctx, dirs, m, top) -> Fit:
    """The table's error at `top` relative to its maximum, from N/2 and N (the Richardson step)."""
    depth_r = float(np.sqrt((ctx.all_vertices ** 2).sum(1).max()))
    vals = [visible_radiance_area(dirs, ctx.all_vertices, ctx.all_tri_idx, ctx.n_emit_vertices, ctx.n_emit,
                                  ctx.emit_normals, m / np.pi, ctx.radius, r, cull_back=ctx.closed,
                                  depth_radius=depth_r) for r in (top // 2, top)]
    peak = max(float(vals[1].max()), 1e-300)
    diff = richardson_step(np.abs(vals[0] - vals[1]), peak)
    return Fit(top, float(np.sqrt(np.mean(diff ** 2))), float(diff.max()))


def choose_resolution(ctx, dirs, m, tolerance) -> TableResolution:
    """The resolution meeting a relative RMS error (of I_max) over the table: a pilot at
    PILOT_TOP / 2 and PILOT_TOP on a spread sample of the directions, extrapolated as N^-p to the
    coarsest ladder resolution that meets it; further pilots there (at most PILOT_MAX_TOP; the
    order measured between two) while it is finer (accuracy/search.py). When even the ladder's top
    misses the tolerance: the top, its estimate and a warning."""
    tol = check_tolerance(tolerance)
    sub = _pilot_dirs(dirs)
    found = search(lambda top: _pilot_fit(ctx, sub, m, top), PILOT_TOP, tol, TABLE_SEARCH)
    order = found.pilots[-1].order if found.pilots[-1].order is not None else PILOT_ORDER
    how = (f"pilot on {len(sub)} directions at " + ", ".join(f"{f.top // 2} and {f.top}" for f in found.pilots)
           + f": error = {RICHARDSON_K} x their RMS difference relative to I_max, scaled as N^-{order:.2f}")
    warnings = () if found.met else (ladder_warning("photometry table", found.resolution, found.rms, tol),)
    return TableResolution(found.resolution, ErrorEstimate(found.rms, found.max, how, RELATIVE).as_dict(), warnings)


def _check_request(emitter, symmetry, c_step_deg, gamma_step_deg, resolution, tolerance, method):
    """(C planes, gamma intervals, resolution) of a valid request; SolverError otherwise."""
    if not isinstance(emitter, Mesh):
        raise SolverError("emitter must be a solver.Mesh (see mesh_from_arrays)")
    if symmetry not in SYMMETRIES:
        raise SolverError(f"unknown symmetry {symmetry!r}; choose one of {', '.join(SYMMETRIES)}")
    nc, ng = check_steps(c_step_deg, gamma_step_deg, symmetry)
    n = PHOTOMETRY_DEFAULT_RESOLUTION if resolution is None else resolution
    if tolerance is not None:
        check_tolerance(tolerance)
    if isinstance(n, (bool, np.bool_)) or not float(n).is_integer() or not (
            RESOLUTION_RANGE[0] <= int(n) <= RESOLUTION_RANGE[1]):
        raise SolverError(f"resolution must be an integer in {RESOLUTION_RANGE[0]}..{RESOLUTION_RANGE[1]}, "
                          f"got {resolution!r}")
    if method not in PHOTOMETRY_METHODS:
        raise SolverError(f"unknown method {method!r}; choose one of {', '.join(PHOTOMETRY_METHODS)}")
    return nc, ng, int(n)


def _emission(emitter, occluders, flux_lm, flux_w, patch_exitance):
    """(context, exitance per emitter triangle, unit of the table, emitted flux)."""
    ctx = build_context(emitter, occluders)
    if ctx.closed and orientation(emitter) == "inward":
        raise SolverError(f"{emitter.name}: the emitter's normals point inward (it would emit into "
                          "itself); flip its faces")
    m, unit = exitance_of(ctx, flux_lm, flux_w, None, patch_exitance)
    return ctx, m, "cd" if unit == "lux" else "W/sr", float((m * ctx.emit_areas).sum())


def _zbuffer(ctx, dirs, m, n, resolution, tolerance, report, decisions):
    """(values per direction, resolution, error estimate) of the orthographic views: at the
    resolution a tolerance chooses (choose_resolution), or at n (estimated with a tolerance)."""
    estimate = not_estimated("not estimated (no tolerance given)").as_dict()
    if tolerance is not None and resolution is None:
        n, estimate, warnings = choose_resolution(ctx, dirs, m, tolerance)
        decisions["resolution"] = f"{n} for tolerance {tolerance:g} (relative RMS of I_max)"
        if warnings:
            decisions["warnings"] = list(warnings)
    elif tolerance is not None:
        fit = _pilot_fit(ctx, _pilot_dirs(dirs), m, n)
        estimate = ErrorEstimate(fit.rms, fit.max, f"pilot at {n // 2} and {n} (resolution given by hand): error = "
                                 f"{RICHARDSON_K} x their RMS difference relative to I_max", RELATIVE,
                                 how_last=True).as_dict()
    depth_r = float(np.sqrt((ctx.all_vertices ** 2).sum(1).max()))
    values = visible_radiance_area(dirs, ctx.all_vertices, ctx.all_tri_idx, ctx.n_emit_vertices,
                                   ctx.n_emit, ctx.emit_normals, m / np.pi, ctx.radius, n,
                                   cull_back=ctx.closed, progress=report, depth_radius=depth_r)
    decisions.update({"pixel_m": 2.0 * ctx.radius / n, "back_faces_culled": bool(ctx.closed)})
    return values, n, estimate


def _symmetrised(c_deg, gamma_deg, c_needed, values, n_inner, symmetry, decisions):
    """(table, symmetry) from the rendered directions: expanded, the symmetry detected or chosen."""
    raw = _expand(c_deg, gamma_deg, c_needed, values, n_inner, symmetry)
    if symmetry == "auto":
        symmetry, dev = detect_symmetry(raw, c_deg)
        decisions["symmetry"] = (f"detected {symmetry} (tolerance {SYMMETRY_TOL:.0%} of I_max; deviations "
                                 + ", ".join(f"{k} {v:.2%}" for k, v in dev.items()) + ")")
    else:
        decisions["symmetry"] = f"chosen: {symmetry}"
    return symmetrise(raw, c_deg, symmetry), symmetry


def compute_photometry(emitter: Mesh, *, flux_lm=None, flux_w=None, occluders=(), c_step_deg=DEFAULT_C_STEP_DEG,
                       gamma_step_deg=DEFAULT_GAMMA_STEP_DEG, resolution=None, symmetry="auto", progress=None,
                       patch_exitance=None, method="auto", tolerance=None) -> PhotometryResult:
    """Type C intensity table of an emitter (module docstring) with its flux balance.

    Exactly one of flux_lm (table in cd), flux_w (W/sr) or patch_exitance (W/m2 per emitter
    triangle, W/sr) sets the emission; the flux is spread uniformly over the emitter's area.
    c_step_deg must divide 360 and gamma_step_deg 180. resolution: pixels across the emitter's
    bounding-sphere diameter (default PHOTOMETRY_DEFAULT_RESOLUTION). symmetry: auto (detected within
    SYMMETRY_TOL), none, quadrant (about C0-C180 and C90-C270), bilateral (about C0-C180) or
    rotational; with a chosen quadrant or bilateral symmetry only the planes it needs are rendered.
    method: auto (analytic when nothing can hide anything: a flat or closed convex emitter and no
    occluders; else zbuffer), zbuffer (orthographic views, formfactors/ortho.py) or analytic
    (sum of L A max(0, n . d) over the emitter's triangles, ignoring every occlusion).
    tolerance: with method zbuffer (or auto choosing it) and no resolution, the target relative RMS
    error of the table (relative to I_max): choose_resolution picks the resolution and
    result.error_estimate says what it expects (decisions['warnings'] when the ladder cannot reach it).
    progress(done, total) returning False cancels (raises Cancelled).
    """
    t0 = time.perf_counter()
    nc, ng, n = _check_request(emitter, symmetry, c_step_deg, gamma_step_deg, resolution, tolerance, method)
    c_step, g_step = 360.0 / nc, 180.0 / ng
    ctx, m, unit, flux_emitted = _emission(emitter, occluders, flux_lm, flux_w, patch_exitance)
    c_deg = np.arange(nc) * c_step
    gamma_deg = np.arange(ng + 1) * g_step
    part = {"quadrant": 90.0, "bilateral": 180.0}.get(symmetry, 360.0)
    c_needed = np.nonzero(c_deg <= part + 1e-9)[0]
    dirs, n_inner = _directions(c_deg, gamma_deg, c_needed)

    def report(done, total):
        if progress is not None and progress(done, total) is False:
            raise Cancelled(f"cancelled after {done} of {total} directions")

    decisions = {}
    if method == "auto":
        method = "analytic" if ctx.convex and not occluders else "zbuffer"
        decisions["visibility"] = ("skipped: the emitter is flat or closed and convex, analytic is exact"
                                   if method == "analytic" else "z-buffer: the emitter can shadow itself"
                                   if not ctx.convex else "z-buffer: occluders are present")
    if method == "analytic":
        values = _analytic_intensity(dirs, ctx.emit_normals, ctx.emit_areas * m / np.pi, report)
        estimate = (exact().as_dict() if ctx.convex and not occluders else
                    not_estimated("not estimated (no tolerance given)").as_dict())
    else:
        values, n, estimate = _zbuffer(ctx, dirs, m, n, resolution, tolerance, report, decisions)
    decisions["directions_rendered"] = int(len(dirs))
    table, symmetry = _symmetrised(c_deg, gamma_deg, c_needed, values, n_inner, symmetry, decisions)
    flux_out = flux_integral(gamma_deg, table)
    k = np.unravel_index(int(np.argmax(table)), table.shape)
    lo, hi = emitter.vertices.min(0), emitter.vertices.max(0)
    return PhotometryResult(
        c_angles_deg=c_deg, gamma_angles_deg=gamma_deg, intensity_cd=table, unit=unit,
        flux_emitted=flux_emitted, flux_out=flux_out, efficiency=flux_out / flux_emitted,
        max_intensity_cd=float(table[k]), max_direction_deg=(float(c_deg[k[0]]), float(gamma_deg[k[1]])),
        beam_angle_deg=beam_angle(c_deg, gamma_deg, table), c_step=c_step, gamma_step=g_step,
        symmetry=symmetry, photometric_centre=(0.5 * (lo + hi)).tolist(), photometric_distance_m=None,
        size_m=(hi - lo).tolist(), method=method, resolution=n if method == "zbuffer" else None,
        decisions=decisions, seconds=time.perf_counter() - t0, error_estimate=estimate)


def _analytic_intensity(dirs, normals, la, report, chunk=2_000_000):
    """I(d) = sum_f L_f A_f max(0, n_f . d), no occlusion (Lambert's cosine law)."""
    out = np.empty(len(dirs))
    step = max(1, chunk // max(1, len(normals)))
    for s in range(0, len(dirs), step):
        out[s:s + step] = np.maximum(dirs[s:s + step] @ normals.T, 0.0) @ la
        report(min(s + step, len(dirs)), len(dirs))
    return out


# ---------------------------------------------------------------------------------------------
# far field: table look-up, photometric distance

DISTANCE_ERROR = 0.01  # the far-field file must predict E within 1 % of the near-field computation
DISTANCE_FLOOR = 0.1  # test points darker than this fraction of their sphere's brightest are not judged
DISTANCE_POINTS = 64  # test points per sphere (a Fibonacci lattice, Gonzalez 2010)
DISTANCE_STEPS = np.geomspace(1.1, 60.0, 14)  # sphere radii in emitter bounding-sphere radii
# near-field reference resolution (focused view, for lamps that shadow themselves): at the default 48
# the focused view's own pixel error on the bundled spiral left 1.5-2.4 % (max over 64 points) even
# at 30 diameters, so the 1 % distance was never reached; at 96, 0.55 % at 30 diameters
# (bench/photometry.py)
DISTANCE_NEAR_RESOLUTION = 96


def intensity_at(result: PhotometryResult, c_deg, gamma_deg) -> np.ndarray:
    """The table interpolated bilinearly in (C, gamma), periodic in C."""
    c = np.asarray(c_deg, float) % 360.0
    g = np.clip(np.asarray(gamma_deg, float), 0.0, 180.0)
    nc = len(result.c_angles_deg)
    fc, fg = c / result.c_step, g / result.gamma_step
    i0 = np.floor(fc).astype(np.int64)
    j0 = np.minimum(np.floor(fg).astype(np.int64), len(result.gamma_angles_deg) - 2)
    tc, tg = fc - i0, fg - j0
    i0, i1 = i0 % nc, (i0 + 1) % nc
    t = result.intensity_cd
    return ((1 - tc) * ((1 - tg) * t[i0, j0] + tg * t[i0, j0 + 1])
            + tc * ((1 - tg) * t[i1, j0] + tg * t[i1, j0 + 1]))


def far_field_irradiance(result: PhotometryResult, points, normals) -> np.ndarray:
    """Inverse-square law with the table: E = I(direction) max(0, n . (c - p)) / |c - p|^3, c the
    photometric centre (lux with a cd table, W/m2 with W/sr). Points in the lamp's coordinates."""
    p = np.asarray(points, float)
    n = np.asarray(normals, float)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    r = p - np.asarray(result.photometric_centre)[None, :]
    d = np.linalg.norm(r, axis=1)
    c, g = type_c_angles(r / d[:, None])
    cosr = np.maximum(0.0, -np.einsum("ij,ij->i", n, r) / d)
    return intensity_at(result, c, g) * cosr / (d * d)


def fibonacci_directions(k: int) -> np.ndarray:
    """k nearly evenly spread unit vectors (the spherical Fibonacci lattice)."""
    i = np.arange(k) + 0.5
    z = 1.0 - 2.0 * i / k
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    s = np.sqrt(1.0 - z * z)
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], 1)


@dataclass
class DistanceResult:
    photometric_distance_m: float | None  # None: not reached within the largest sphere tested
    distances_m: np.ndarray                # sphere radii tested
    max_error: np.ndarray                  # per sphere: max |E_far / E_near - 1| over the judged points
    rms_error: np.ndarray
    error: float
    near_method: str
    near_resolution: int | None
    seconds: float


def photometric_distance(emitter: Mesh, result: PhotometryResult, *, flux_lm=None, flux_w=None,
                         occluders=(), error=DISTANCE_ERROR, radii=None, points=DISTANCE_POINTS,
                         method="auto", resolution=DISTANCE_NEAR_RESOLUTION,
                         progress=None) -> DistanceResult:
    """The smallest distance from the photometric centre beyond which the table (inverse-square
    law, interpolated) predicts the illuminance within `error` of compute_irradiance, on spheres
    of `points` test points facing the centre. Judged where E_near >= DISTANCE_FLOOR x the sphere's
    brightest point. The distance is the first sphere from which every larger one passes,
    interpolated (log-linear) with the last failing one; radii default to DISTANCE_STEPS x the
    emitter's bounding-sphere radius. Give the same flux as for the table."""
    t0 = time.perf_counter()
    lo, hi = emitter.vertices.min(0), emitter.vertices.max(0)
    centre = 0.5 * (lo + hi)
    radius = float(np.sqrt(((emitter.vertices - centre) ** 2).sum(1).max()))
    dists = radius * (DISTANCE_STEPS if radii is None else np.asarray(radii, float) / radius)
    dirs = fibonacci_directions(points)
    pts = (centre[None, None, :] + dists[:, None, None] * dirs[None, :, :]).reshape(-1, 3)
    nrm = -np.repeat(dirs[None], len(dists), 0).reshape(-1, 3)
    near = compute_irradiance(emitter, pts, nrm, flux_lm=flux_lm, flux_w=flux_w, occluders=occluders,
                              method=method, resolution=resolution, progress=progress)
    e_near = near.irradiance.reshape(len(dists), points)
    e_far = far_field_irradiance(result, pts, nrm).reshape(len(dists), points)
    judged = e_near >= DISTANCE_FLOOR * e_near.max(1, keepdims=True)
    rel = np.where(judged, np.abs(e_far / np.where(judged, e_near, 1.0) - 1.0), 0.0)
    max_err = rel.max(1)
    rms = np.sqrt((rel ** 2).sum(1) / np.maximum(judged.sum(1), 1))
    ok = max_err <= error
    dist = None
    if ok[-1]:
        k = len(ok) - 1
        while k > 0 and ok[k - 1]:
            k -= 1
        if k == 0:
            dist = float(dists[0])
        else:  # interpolate log(distance) where the error crosses `error`
            a, b = np.log(max_err[k - 1]), np.log(max(max_err[k], 1e-12))
            t = (a - np.log(error)) / (a - b) if a != b else 1.0
            dist = float(np.exp(np.log(dists[k - 1]) + t * (np.log(dists[k]) - np.log(dists[k - 1]))))
    return DistanceResult(photometric_distance_m=dist, distances_m=dists, max_error=max_err, rms_error=rms,
                          error=error, near_method=near.method, near_resolution=near.resolution,
                          seconds=time.perf_counter() - t0)


def downward_flux(result: PhotometryResult) -> float:
    """Flux below the horizontal (gamma < 90), same quadrature as flux_integral; the table is
    interpolated linearly at gamma = 90 when that is not one of its angles."""
    g, t = result.gamma_angles_deg, result.intensity_cd
    keep = g < 90.0
    g90 = np.append(g[keep], 90.0)
    t90 = np.column_stack([t[:, keep], intensity_at(result, result.c_angles_deg, np.full(len(t), 90.0))])
    return flux_integral(g90, t90)


def irradiance_with_far_field(emitter: Mesh, points, normals, *, flux_lm=None, flux_w=None, occluders=(),
                              table: PhotometryResult | None = None, distance_m: float | None = None,
                              error=DISTANCE_ERROR, method="auto", resolution=None, progress=None):
    """compute_irradiance, with the receivers at least distance_m from the photometric centre
    served by the table look-up (far_field_irradiance) instead of a z-buffer each.

    table: the lamp's PhotometryResult for the same flux (computed here at the defaults when not
    given); distance_m: where the table is good to `error` (photometric_distance, computed here
    when not given; None from it means "nowhere", so every receiver is computed). Returns the
    IrradianceResult of the near receivers' computation with every receiver's irradiance, and
    decisions["far_field"] (the distance and why) and decisions["far_field_receivers"] (how many
    were looked up). The per-patch and form-factor fields cover the near receivers only (the
    look-up has no form factors): form_factor is NaN for the far ones."""
    t0 = time.perf_counter()
    p = np.asarray(points, float)
    n = np.asarray(normals, float)
    if table is None:
        table = compute_photometry(emitter, flux_lm=flux_lm, flux_w=flux_w, occluders=occluders,
                                   progress=progress)
    if distance_m is None:
        distance_m = photometric_distance(emitter, table, flux_lm=flux_lm, flux_w=flux_w, occluders=occluders,
                                          error=error, progress=progress).photometric_distance_m
    d = np.linalg.norm(p - np.asarray(table.photometric_centre)[None, :], axis=1)
    far = d >= distance_m if distance_m is not None else np.zeros(len(p), dtype=bool)
    e = np.empty(len(p))
    ff = np.full(len(p), np.nan)
    e[far] = far_field_irradiance(table, p[far], n[far])
    if far.all():
        res = IrradianceResult(irradiance=e, unit="lux" if flux_lm is not None else "W/m2", form_factor=ff,
                               patch_irradiance_sum=np.zeros(0), exitance=np.zeros(0),
                               emitter_area_m2=float("nan"), emitter_triangles=len(emitter.triangles),
                               method="far field", resolution=None, decisions={})
    else:
        res = compute_irradiance(emitter, p[~far], n[~far], flux_lm=flux_lm, flux_w=flux_w,
                                 occluders=occluders, method=method, resolution=resolution, progress=progress)
        e[~far] = res.irradiance
        ff[~far] = res.form_factor
        res.irradiance, res.form_factor = e, ff
    res.decisions["far_field"] = (f"table look-up beyond {distance_m:.4g} m (the photometric distance for "
                                  f"{error:.1%})" if distance_m is not None else
                                  f"not used: the table is not within {error:.1%} at any tested distance")
    res.decisions["far_field_receivers"] = int(far.sum())
    res.seconds = time.perf_counter() - t0
    return res


# ---------------------------------------------------------------------------------------------
# a luminaire from a solved scene: the lamps' own light plus what every surface reflects

def scene_emission(scene, result) -> tuple[Mesh, np.ndarray, float]:
    """(mesh, exitance per triangle, lamps' flux) of a solved scene seen from outside: every
    emitter's own triangles at its exitance (flux / area), plus every exchange patch at its
    front-side radiosity (result.patch_radiosity; a reflecting lamp's patches carry their reflected
    light on top of the lamp's own). Lambertian surfaces: the luminaire's intensity is the sum of
    L x projected visible area over all of it (Ashdown 1993, near-field photometry), its back
    faces hiding without emitting. Units: lm/m2 (table in cd) or W/m2, as the scene's emitters."""
    pr = result.patch_radiosity
    corners, obj, bvals = pr["corners"], pr["object"], pr["radiosity"]
    parts, values, lamp_flux = [], [], 0.0
    for k, o in enumerate(scene.objects):
        if o.role != "emitter":
            continue
        flux = emitted_flux(o)
        lamp_flux += flux
        own = flux / float(triangle_geometry(o.mesh.corners)[2].sum())
        sel = obj == k
        if sel.any():  # the lamp's patches are in the exchange: own exitance + what it reflects
            parts.append(corners[sel])
            values.append(own + bvals[sel])
        else:
            parts.append(o.mesh.corners)
            values.append(np.full(len(o.mesh.triangles), own))
    others = ~np.isin(obj, [k for k, o in enumerate(scene.objects) if o.role == "emitter"])
    parts.append(corners[others])
    values.append(bvals[others])
    c = np.concatenate(parts)
    mesh = Mesh(vertices=c.reshape(-1, 3), triangles=np.arange(3 * len(c)).reshape(-1, 3), name="luminaire")
    return mesh, np.concatenate(values), lamp_flux


def scene_photometry(scene, result, **kw) -> PhotometryResult:
    """compute_photometry of a solved scene's luminaire (scene_emission): flux_emitted is the lamps'
    flux, efficiency = flux_out / flux_emitted; for a lamp in a reflector with nothing around it
    flux_out is the scene's escaped flux computed a second, independent way (orthographic views
    instead of the exchange's hemicubes and the lamp side's samples)."""
    mesh, exitance, lamp_flux = scene_emission(scene, result)
    r = compute_photometry(mesh, patch_exitance=exitance, **kw)
    r.unit = "cd" if scene.flux_unit == "lm" else "W/sr"
    r.flux_emitted = lamp_flux
    r.efficiency = r.flux_out / lamp_flux
    r.decisions["scene"] = (f"{len(mesh.triangles)} triangles: the lamps' own and every exchange patch "
                            "at its radiosity (front sides; back faces hide)")
    return r
