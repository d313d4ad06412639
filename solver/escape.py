"""Lamp escape efficiency: the fraction of the emitted flux that leaves without striking the lamp.

A receiver is placed on each emitter patch (or an evenly spread sample of them), at its centroid
moved a hair along its normal, facing the emitting side; its form factor to the whole lamp, with
the lamp's own z-buffered self-occlusion, is F_i. For uniform exitance the self form factor is the
area-weighted mean F_self = sum_i A_i F_i / sum_i A_i (reciprocity: A_i F_i->lamp is the flux
fraction from patch i that hits the lamp), and the escape fraction is 1 - F_self. A patch cannot
see itself: its own plane is below its receiver's horizon.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .errors import SolverError
from .irradiance import irradiance_steps, run_steps
from .mesh import Mesh, bounding_sphere, make_patches

ESCAPE_METHODS = ("hemicube", "hybrid", "analytic", "paper")
OFFSET_REL = 1e-6  # receiver offset along the patch normal, in lamp radii


@dataclass
class EscapeResult:
    escape_fraction: float
    self_form_factor: float
    per_patch_self_ff: np.ndarray  # (S,) F_i for the sampled patches
    sample_indices: np.ndarray  # (S,) which emitter patches were sampled
    emitter_area_m2: float
    method: str
    resolution: int | None
    samples: int
    seconds: float


def escape_steps(emitter: Mesh, *, method="hemicube", resolution=None, patch_size_m=None,
                 max_samples=None, chunk=None):
    """Generator form of compute_escape (yields (done, total), returns the EscapeResult)."""
    t0 = time.perf_counter()
    if method not in ESCAPE_METHODS:
        raise SolverError(f"escape: unknown method {method!r}; choose one of {', '.join(ESCAPE_METHODS)}")
    patches = make_patches(emitter, patch_size_m)
    n = len(patches)
    if max_samples is not None:
        if int(max_samples) < 1:
            raise SolverError(f"escape: max_samples must be >= 1, got {max_samples}")
        idx = np.unique(np.linspace(0, n - 1, min(n, int(max_samples))).round().astype(np.int64))
    else:
        idx = np.arange(n)
    _, radius = bounding_sphere(emitter.vertices)
    pts = patches.centroids[idx] + OFFSET_REL * radius * patches.normals[idx]
    res = yield from irradiance_steps(emitter, pts, patches.normals[idx], exitance_w_m2=1.0,
                                      method=method, resolution=resolution,
                                      emitter_patch_size_m=patch_size_m, chunk=chunk)
    a = patches.areas[idx]
    f = res.form_factor
    f_self = float((a * f).sum() / a.sum())
    return EscapeResult(escape_fraction=1.0 - f_self, self_form_factor=f_self, per_patch_self_ff=f,
                        sample_indices=idx, emitter_area_m2=float(patches.areas.sum()),
                        method=res.method, resolution=res.resolution, samples=len(idx),
                        seconds=time.perf_counter() - t0)


def compute_escape(emitter: Mesh, *, method="hemicube", resolution=None, patch_size_m=None,
                   max_samples=None, progress=None, chunk=None) -> EscapeResult:
    """Escape fraction and self form factor of a lamp (see the module docstring).

    method: hemicube (default; delta form factors), hybrid (analytic form factors times z-buffer
    visibility), analytic (no occlusion: exact only when no part of the lamp can hide another from
    any of its own patches, e.g. two convex tubes), paper. max_samples spreads that many receivers
    evenly over the patches instead of one per patch.
    """
    return run_steps(escape_steps(emitter, method=method, resolution=resolution,
                                  patch_size_m=patch_size_m, max_samples=max_samples, chunk=chunk),
                     progress)
