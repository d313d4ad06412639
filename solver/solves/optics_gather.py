"""Irradiance at points from a luminaire with mirrors and covers (issue 21): what the scene solve
(radiosity/luminaires.py) takes as a luminaire's light on its receivers and grids, near or far.

For a point x with unit normal n,

    E(x) = integral over directions w of L(x, w) max(0, n . w) dw,

where L is what a ray from x along w collects in the luminaire: M / pi on a lamp's front, B / pi on
a diffuse unit (B from the forward balance, optics.flux_balance), continued through every mirror,
lobe and pane exactly as a pixel of a parallel view is (optics.trace_views); a ray that meets
anything that is not part of the luminaire (the room: the parts given as `black`) brings nothing.
All the luminaire's light reaching x comes from directions within the cone of its bounding sphere
(centre c, radius R): a cap about the direction to c of half-angle asin(R / |x - c|), or the whole
hemisphere about n for a point within the sphere (on the luminaire itself: its reflector). The cap
is cut into N x N cells of equal solid angle: the square to the unit disk by the concentric map
(Shirley & Chiu, "A low distortion map between disk and square", JGT 2(3), 1997), the disk to the
cap by Lambert's azimuthal equal-area projection (cos theta = 1 - r^2 (1 - cos alpha): the disk's
area element r dr is the cap's solid angle element d(cos theta) / 2, up to the constant). Each
cell's ray weighs Omega_cap / N^2 x max(0, n . w). Like a z-buffered view there is no sampling
noise, only the cells' discretisation, estimated from the grid's two checkerboard halves (as the
intensity table: optics.HALVES_FACTOR), combined with the spread of the replicates' B. The grid
is shifted per point by the R2 sequence (Roberts 2018) so that neighbouring points do not share
one aliasing pattern.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.materials import lobe_quadrature, tangent_basis
from .optics import HALVES_FACTOR, VIEW_RAYS, Geometry, ViewRays, trace_views

MIN_RESOLUTION, MAX_RESOLUTION = 8, 256


@dataclass(frozen=True)
class PointLight:
    """The luminaire's irradiance at each point (P,), its error's two parts, the rays traced."""

    e: np.ndarray
    pixel_error: np.ndarray
    b_error: np.ndarray
    rays: int

    @property
    def error(self) -> np.ndarray:
        return np.sqrt(self.pixel_error ** 2 + self.b_error ** 2)


def concentric_disk(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(r, phi) of points (a, b) of the square [-1, 1]^2 on the unit disk, area-preserving up to
    the constant pi / 4 (Shirley & Chiu 1997)."""
    big = np.abs(a) > np.abs(b)
    safe_a = np.where(a == 0, 1.0, a)
    safe_b = np.where(b == 0, 1.0, b)
    r = np.where(big, a, b)
    phi = np.where(big, 0.25 * np.pi * b / safe_a, 0.5 * np.pi - 0.25 * np.pi * a / safe_b)
    phi = np.where((a == 0) & (b == 0), 0.0, phi)
    return np.abs(r), np.where(r < 0, phi + np.pi, phi)


def cap_rays(points: np.ndarray, normals: np.ndarray, centre: np.ndarray, radius: float, n: int,
             index: np.ndarray) -> ViewRays:
    """The N x N cell rays of each point's cap (module docstring); cells below the point's horizon
    are left out. view = the point's position in `points`; index: each point's own number (its
    grid's R2 offset)."""
    p = np.asarray(points, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    to_c = centre[None, :] - p
    dist = np.linalg.norm(to_c, axis=1)
    inside = dist <= radius * (1.0 + 1e-9)
    axis = np.where(inside[:, None], nrm, to_c / np.where(dist > 0, dist, 1.0)[:, None])
    cos_a = np.where(inside, 0.0, np.sqrt(np.maximum(1.0 - (radius / np.where(inside, 1.0, dist)) ** 2, 0.0)))
    t1, t2 = tangent_basis(axis)
    ix, iy = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    ix, iy = ix.ravel(), iy.ravel()
    jx = (np.asarray(index) * 0.7548776662466927 + 0.5) % 1.0
    jy = (np.asarray(index) * 0.5698402909980532 + 0.5) % 1.0
    a = 2.0 * (ix[None, :] + jx[:, None]) / n - 1.0  # (P, N^2): each cell's point, the offset per point
    b = 2.0 * (iy[None, :] + jy[:, None]) / n - 1.0
    r, phi = concentric_disk(a, b)
    cos_t = 1.0 - r * r * (1.0 - cos_a[:, None])
    sin_t = np.sqrt(np.maximum(1.0 - cos_t * cos_t, 0.0))
    w = (cos_t[..., None] * axis[:, None, :] + (sin_t * np.cos(phi))[..., None] * t1[:, None, :]
         + (sin_t * np.sin(phi))[..., None] * t2[:, None, :])
    cos_n = np.einsum("pkj,pj->pk", w, nrm)
    omega = 2.0 * np.pi * (1.0 - cos_a) / (n * n)
    keep = cos_n > 0
    view = np.broadcast_to(np.arange(len(p))[:, None], keep.shape)[keep]
    half = np.broadcast_to(((ix + iy) % 2)[None, :], keep.shape)[keep]
    turn = 2.0 * np.pi * ((np.arange(n * n)[None, :] * 0.6180339887498949
                           + np.asarray(index)[:, None] * 0.3819660112501051) % 1.0)
    return ViewRays(np.repeat(p, keep.sum(1), axis=0), w[keep], view, half, turn[keep],
                    (omega[:, None] * cos_n)[keep])


def point_light(geo: Geometry, points: np.ndarray, normals: np.ndarray, centre: np.ndarray, radius: float,
                b_rep: np.ndarray, n: int, lobe_n=None, index0: int = 0) -> PointLight:
    """The luminaire's irradiance at the points (module docstring). geo: the luminaire's parts first
    (their diffuse units numbered as in the forward balance, b_rep (R, U) their B per replicate),
    then the black parts that only block; centre, radius: the luminaire's bounding sphere; n:
    cells across each cap."""
    rule = None if not lobe_n or min(lobe_n) < 1 else (lambda spread: lobe_quadrature(spread, lobe_n[0], lobe_n[1]))
    n_pts = len(points)
    emit = np.zeros((n_pts, 2))
    diff = np.zeros((n_pts, 2, len(b_rep)))
    rays = 0
    step = max(1, VIEW_RAYS // (n * n))
    for s in range(0, n_pts, step):
        sl = slice(s, min(s + step, n_pts))
        k = sl.stop - sl.start
        vr = cap_rays(points[sl], normals[sl], centre, radius, n, index0 + np.arange(sl.start, sl.stop))
        vs = trace_views(geo, vr, k, rule)
        rays += vs.rays
        emit[sl] = vs.emit
        for r in range(len(b_rep)):
            diff[sl, :, r] = np.bincount(vs.vh, weights=vs.weight * b_rep[r][vs.unit], minlength=2 * k).reshape(-1, 2)
    halves = emit + diff.mean(2)
    rep = diff.sum(1)
    b_err = rep.std(1, ddof=1) / math.sqrt(rep.shape[1]) if rep.shape[1] > 1 else np.zeros(n_pts)
    return PointLight(halves.sum(1), HALVES_FACTOR * np.abs(halves[:, 0] - halves[:, 1]), b_err, rays)


def relative_rms(light: PointLight, floor: float = 1e-3) -> tuple[float, float]:
    """(RMS, max) of the relative error over the points whose E is at least `floor` x the largest
    (the points the luminaire lights; a point it does not light has E = 0 +- 0)."""
    e = light.e
    lit = e > floor * max(float(e.max()) if len(e) else 0.0, 1e-300)
    if not lit.any():
        return 0.0, 0.0
    rel = light.error[lit] / e[lit]
    return float(np.sqrt(np.mean(rel ** 2))), float(rel.max())


def resolution_for(pilot: PointLight, n0: int, target: float) -> int:
    """Cells across a cap for a relative RMS pixel error `target`, from a pilot at n0 (the pixel
    error falls as N^-1.5 as the z-buffer's: docs/photometry.md), within MIN_RESOLUTION..MAX_RESOLUTION."""
    rel, _ = relative_rms(PointLight(pilot.e, pilot.pixel_error, np.zeros_like(pilot.e), pilot.rays))
    if rel <= 0:
        return MIN_RESOLUTION
    return int(np.clip(math.ceil(n0 * (rel / target) ** (2.0 / 3.0)), MIN_RESOLUTION, MAX_RESOLUTION))


def pixel_rms(light: PointLight) -> float:
    """The relative RMS of the cells' error alone (relative_rms without the replicates' B)."""
    return relative_rms(PointLight(light.e, light.pixel_error, np.zeros_like(light.e), light.rays))[0]


def refined_resolution(n0: int, rms0: float, n1: int, rms1: float, target: float) -> int | None:
    """Cells across a cap for a relative RMS cells' error `target` after a pilot (n0, rms0) and a run
    (n1 > n0, rms1) that missed it, at the rate measured between them (rms ~ N^-p, p = ln(rms0 /
    rms1) / ln(n1 / n0) taken within 0.5 ... 1.5: the N^-1.5 of resolution_for is the best case; a
    cap whose light comes through many mirror images' edges converges slower, the mirror tube about
    as N^-0.8), 10 % more for the rate's own error; None: the target is met, or n1 is
    MAX_RESOLUTION already."""
    if not rms1 > target or n1 >= MAX_RESOLUTION:
        return None
    p = math.log(rms0 / rms1) / math.log(n1 / n0) if rms0 > rms1 > 0 and n1 > n0 else 0.5
    p = min(max(p, 0.5), 1.5)
    return int(np.clip(math.ceil(1.1 * n1 * (rms1 / target) ** (1.0 / p)), n1 + 1, MAX_RESOLUTION))
