"""The photometry of a scene whose luminaire has mirrors or covers (issue 21): the intensity table,
flux out and light output ratio by the luminaire optics (optics.compute_optics: the forward flux
balance with extended form factors, Rushmeier & Torrance 1990, and backward parallel views with
specular continuation; docs/optics.md), returned as photometry.py's PhotometryResult so that the
IES / LDT / polar plot writers take it as they take a diffuse scene's.

The whole scene is the luminaire (as scene_photometry treats a diffuse scene): every object a part
with its material, the emitters at their exitance.
"""
from __future__ import annotations

import time

import numpy as np

from ..accuracy.estimate import ErrorEstimate
from ..core.errors import SolverError
from .glare import SampledArea
from .optics import OpticsResult, compute_optics, luminaire_of
from .photometry import SYMMETRY_TOL, PhotometryResult, allowed_symmetries, beam_angle, check_steps, \
    detect_symmetry, flux_integral, symmetrise


def luminaire_photometry(scene, *, c_step_deg=5.0, gamma_step_deg=2.5, resolution=None, symmetry="auto",
                         tolerance=None, workers: int = 1) -> tuple[PhotometryResult, OpticsResult]:
    """(PhotometryResult, OpticsResult) of the scene as one luminaire. resolution: pixels across
    the luminaire's bounding diameter (fixed; the error is still estimated); else tolerance, the
    target relative RMS error of the table (of I_max), picks resolution and rays by a pilot.
    symmetry: auto (detected within SYMMETRY_TOL of I_max and then averaged over), none, or one
    the C step allows; the full table is always computed, every direction at or below the
    horizontal at full resolution (optics.intensity_table's full_below: the datasheet's luminous
    area and luminance I / A_p there, optics_luminous_area, are as good as the bright directions').
    workers: processes for the backward views (the same numbers as one)."""
    t0 = time.perf_counter()
    check_steps(c_step_deg, gamma_step_deg, "none")
    if symmetry not in ("auto", *allowed_symmetries(c_step_deg)):
        raise SolverError(f"symmetry {symmetry!r} is not possible with C step {c_step_deg:g} degrees "
                          f"(allowed: auto, {', '.join(allowed_symmetries(c_step_deg))})")
    lum = luminaire_of(scene)
    if lum.lamp_flux <= 0:
        raise SolverError("the scene's luminaire emits nothing (no emitter with a positive flux)")
    if resolution is not None:
        opt = compute_optics(lum, c_step_deg=c_step_deg, gamma_step_deg=gamma_step_deg, resolution=int(resolution),
                             full_below=True, workers=workers)
    else:
        opt = compute_optics(lum, c_step_deg=c_step_deg, gamma_step_deg=gamma_step_deg,
                             tolerance=tolerance if tolerance is not None else 0.01, full_below=True,
                             workers=workers)
    return _as_photometry(scene, opt, symmetry, time.perf_counter() - t0), opt


def _as_photometry(scene, opt: OpticsResult, symmetry: str, seconds: float) -> PhotometryResult:
    c_deg, g_deg = opt.c_angles_deg, opt.gamma_angles_deg
    decisions = {"optics": dict(opt.decisions), "optics_settings": dict(opt.settings)}
    if symmetry == "auto":
        symmetry, dev = detect_symmetry(opt.intensity, c_deg)
        decisions["symmetry"] = (f"detected {symmetry} (tolerance {SYMMETRY_TOL:.0%} of I_max; deviations "
                                 + ", ".join(f"{k} {v:.2%}" for k, v in dev.items()) + ")")
    else:
        decisions["symmetry"] = f"chosen: {symmetry}"
    table = symmetrise(opt.intensity, c_deg, symmetry)
    flux_out = flux_integral(g_deg, table)
    k = np.unravel_index(int(np.argmax(table)), table.shape)
    verts = np.concatenate([o.mesh.vertices for o in scene.objects])
    lo, hi = verts.min(0), verts.max(0)
    emitted = opt.flux_emitted
    decisions["flux"] = (f"forward balance: flux out {opt.flux_out:.6g} +- {opt.flux_out_se:.2g} (standard error), "
                         f"bare lamps {opt.bare_flux_out:.6g}, LOR {opt.lor:.5f} +- {opt.lor_se:.2g}; "
                         f"the table's integral {flux_out:.6g}")
    decisions["absorbed"] = dict(opt.absorbed)
    estimate = ErrorEstimate(opt.rms_error, float(np.abs(opt.intensity_error).max() / opt.max_intensity)
                             if opt.max_intensity > 0 else 0.0,
                             "optics: pixel halves and the replicates' spread of B, relative to I_max").as_dict()
    return PhotometryResult(
        c_angles_deg=c_deg, gamma_angles_deg=g_deg, intensity_cd=table,
        unit="cd" if scene.flux_unit == "lm" else "W/sr", flux_emitted=emitted, flux_out=flux_out,
        efficiency=flux_out / emitted, max_intensity_cd=float(table[k]),
        max_direction_deg=(float(c_deg[k[0]]), float(g_deg[k[1]])), beam_angle_deg=beam_angle(c_deg, g_deg, table),
        c_step=float(c_deg[1] - c_deg[0]) if len(c_deg) > 1 else 360.0,
        gamma_step=float(g_deg[1] - g_deg[0]), symmetry=symmetry,
        photometric_centre=(0.5 * (lo + hi)).tolist(), photometric_distance_m=None, size_m=(hi - lo).tolist(),
        method="optics", resolution=int(opt.settings.get("resolution") or 0) or None, decisions=decisions,
        seconds=seconds, error_estimate=estimate)


def optics_luminous_area(opt: OpticsResult, symmetry: str) -> SampledArea:
    """A_p(C, gamma), the luminaire's projected luminous area toward each direction of its table,
    for the datasheet's luminance and UGR (solves/datasheet.py): the area of the backward parallel
    views' pixels whose ray carries light, that is reaches a lamp's front or a lit diffuse side
    (B > 0), directly or through mirrors and panes (optics.luminous_area), averaged over the
    table's symmetry as the table is (so that light and area are zero together)."""
    if opt.luminous_area_m2 is None:
        raise SolverError("the optics solve computed no luminous area (a table of given directions)")
    area = symmetrise(opt.luminous_area_m2, opt.c_angles_deg, symmetry)
    peak = float(area.max())
    err = float(np.sqrt((opt.luminous_area_error_m2 ** 2).mean()) / peak) if peak > 0 else 0.0
    res = opt.settings.get("resolution")
    return SampledArea(np.asarray(opt.c_angles_deg, float), np.asarray(opt.gamma_angles_deg, float), area,
                       f"hemilux's projected luminous area through the luminaire's mirrors and covers: the "
                       f"pixels of the intensity table's parallel views ({res} px across the luminaire) whose "
                       f"backward ray reaches a lamp's front or a lit diffuse side, directly or through "
                       f"mirrors and panes, on the table's grid ({symmetry} symmetry, as the table), "
                       f"interpolated; pixel error {err:.2%} RMS of the largest area")
