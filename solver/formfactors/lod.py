"""A level of detail for the emitter: a coarse mesh for the receivers whose focused-view pixel spans
more than the lamp's fine triangles (issue 11, item 4).

Vertex clustering (core/simplify.py, Rossignac & Borrel 1993) on a grid of cubic cells of side h,
split by the vertex normal's nearest axis direction (axis_classes: 6 classes), so that two surfaces
that face each other across a gap narrower than a cell (the legs of a 4U stick are 3 mm apart) never
merge. The representative is the quadric point (quadric_points: Garland & Heckbert 1997, as
Lindstrom 2000 uses it for clustering): on a tube it lies on the surface where the tangent planes
meet, where the mean vertex would lie inside the curve and shrink the tube (measured without the
normal classes: spiral_3t_p22_open_fine, desk 11 x 11, focused 48, cells of 2.5 mm, about 2.3
pixels: mean error against focused 256 on the fine mesh -0.58 % with the mean vertex, +0.15 % with
the quadric point, as the fine mesh's own).

Exitance: a receiver sees M times the emitting surface it projects, so the coarse triangles get the
fine lamp's exitance M = flux / fine area. The coarse surface lies within a cell of the fine one and
so projects the same area to within the cell's share of the silhouette: it sends the fine lamp's
flux to the outside. Its own area is not the fine area (folds and slivers inside the cells add area
no receiver sees: +3 % in the run above), which is why flux / coarse area would be wrong (-2.6 %
there; 1.5 % RMS from the fine answer in tests/test_lod.py, cells of 3 pixels). Whether the coarse
mesh is good enough for a run is measured, not assumed: accuracy/resolution.py compares it with the
fine mesh on the pilot's receivers.

    cluster_mesh(vertices, triangles, cell_m) -> (coarse vertices, coarse triangles, fine_to_coarse)
    spread_to_fine(coarse_values, fine_to_coarse, fine_areas) -> (T,) per fine triangle
"""
from __future__ import annotations

import numpy as np

from ..core.mesh import weld_index
from ..core.simplify import axis_classes, quadric_points, vertex_clustering


def cluster_mesh(vertices: np.ndarray, triangles: np.ndarray, cell_m: float, lids=None):
    """The emitter's level of detail on cells of side cell_m: vertex clustering with the normal
    classes and the quadric point (module docstring; core/simplify.vertex_clustering).

    Returns (coarse vertices (K, 3), coarse triangles (Tc, 3), fine_to_coarse (T,)): the coarse
    triangle each fine triangle became, -1 for one that collapsed. A coarse triangle keeps the
    corner order (the orientation) of its first fine source. Every coarse vertex lies in the cell
    of its fine vertices, so every point of the coarse mesh is within cell_m sqrt(3) of the fine
    mesh's vertices' cells. lids: (vertices, triangles) of the non-emitting lids on an open emitter's
    holes (mesh.cap_holes), whose rim vertices repeat the emitter's: the normal classes are then those
    of the closed surface, so that an open lamp clusters as the same lamp capped does (at an open rim
    the tube's faces alone would tilt the vertex normals inward and split its clusters)."""
    return vertex_clustering(vertices, triangles, cell_m, _classes(vertices, triangles, lids), quadric_points)


def _classes(vertices, triangles, lids):
    """axis_classes of the emitter's vertices, over the emitter and its lids (welded by position)."""
    if lids is None or not len(lids[1]):
        return axis_classes(vertices, triangles)
    lv, lt = lids
    both = np.concatenate([vertices, lv])
    first = weld_index(both)  # each position's first copy: an emitter vertex where the lid's rim repeats it
    tri = np.concatenate([triangles, lt + len(vertices)])
    return axis_classes(both, first[tri])[:len(vertices)]


def spread_to_fine(coarse_values: np.ndarray, f2c: np.ndarray, fine_areas: np.ndarray) -> np.ndarray:
    """(T,) a per-coarse-triangle quantity shared among the fine triangles that became it, by area
    (collapsed fine triangles get 0); the total is kept."""
    live = f2c >= 0
    share = np.bincount(f2c[live], weights=fine_areas[live], minlength=len(coarse_values))
    out = np.zeros(len(f2c))
    out[live] = coarse_values[f2c[live]] * fine_areas[live] / share[f2c[live]]
    return out
