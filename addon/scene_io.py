"""bpy -> numpy: the geometry of objects as the solver needs it (evaluated, world space, metres).

The only place that reads geometry from Blender; it contains no physics.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..solver import SolverError

MESH_LIKE = {"MESH", "CURVE", "SURFACE", "META", "FONT"}


def metres_per_unit(scene) -> float:
    """Metres per Blender unit: the scene's unit scale (0.001 for a scene modelled in millimetres)."""
    s = float(scene.unit_settings.scale_length)
    return s if s > 0 else 1.0


@dataclass
class Geometry:
    """An object's evaluated mesh (modifiers applied) as triangles in world space and metres."""

    name: str
    vertices: np.ndarray        # (V, 3) float64, metres, world space
    triangles: np.ndarray       # (T, 3) int64 indices into vertices (Blender's loop triangles)
    tri_polygon: np.ndarray     # (T,) the polygon each triangle belongs to
    uv: np.ndarray | None       # (T, 3, 2) the active UV map at the triangle corners, if any
    topology: tuple             # (vertices, polygons, loops) of the evaluated mesh
    triangles_only: bool        # every polygon of the evaluated mesh is a triangle
    local_from_world: np.ndarray  # (4, 4): world metres -> the object's local Blender units


def read_geometry(obj, depsgraph, m_per_unit: float) -> Geometry:
    """Read `obj` through the depsgraph: modifiers, constraints and drivers applied."""
    if obj.type not in MESH_LIKE:
        raise SolverError(f"{obj.name}: a {obj.type.lower()} object has no surface; "
                          f"give it the role None")
    ev = obj.evaluated_get(depsgraph)
    if not ev.is_evaluated:
        raise SolverError(f"{obj.name} is disabled in the viewport or its collection is excluded: "
                          f"enable it, or give it the role None")
    me = ev.to_mesh()
    try:
        nv, nt = len(me.vertices), len(me.loop_triangles)
        if nt == 0:
            raise SolverError(f"{obj.name}: the mesh has no faces")
        co = np.empty(nv * 3, np.float64)
        me.vertices.foreach_get("co", co)
        tri = np.empty(nt * 3, np.int64)
        me.loop_triangles.foreach_get("vertices", tri)
        tri_poly = np.empty(nt, np.int64)
        me.loop_triangles.foreach_get("polygon_index", tri_poly)
        uv = None
        if me.uv_layers.active is not None:
            loops = np.empty(nt * 3, np.int64)
            me.loop_triangles.foreach_get("loops", loops)
            loop_uv = np.empty(len(me.loops) * 2, np.float64)
            me.uv_layers.active.data.foreach_get("uv", loop_uv)
            uv = loop_uv.reshape(-1, 2)[loops].reshape(nt, 3, 2)
        totals = np.empty(len(me.polygons), np.int64)
        me.polygons.foreach_get("loop_total", totals)
        topology = (nv, len(me.polygons), len(me.loops))
        world = np.array(ev.matrix_world, dtype=np.float64)
    finally:
        ev.to_mesh_clear()
    v = co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]
    tri = tri.reshape(-1, 3)
    if np.linalg.det(world[:3, :3]) < 0:
        # a mirroring transform reverses the winding: reverse it back, so that the right-hand
        # normals in world space are the sides Blender shows as front
        tri = tri[:, ::-1]
        uv = None if uv is None else uv[:, ::-1]
    scale = np.diag([m_per_unit, m_per_unit, m_per_unit, 1.0])
    return Geometry(obj.name, v * m_per_unit, tri, tri_poly, uv, topology,
                    bool((totals == 3).all()), np.linalg.inv(scale @ world))


def mesh_topology(mesh) -> tuple:
    """(vertices, polygons, loops) of a bpy Mesh, comparable with Geometry.topology."""
    return len(mesh.vertices), len(mesh.polygons), len(mesh.loops)
