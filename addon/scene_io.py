"""bpy -> numpy: the geometry of objects as the solver needs it (evaluated, world space, metres).

The only place that reads geometry from Blender; it contains no physics.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import solver
from ..solver import SolverError
from ..solver.core.materials import MAX_SPREAD_DEG
from ..solver.core.mesh import DEGENERATE_REL, Mesh, triangle_geometry
from . import compat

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


# --- objects -> solver inputs ----------------------------------------------------------------

@dataclass
class ReceiverInput:
    name: str
    mesh: Mesh                     # the usable triangles (world space, metres)
    patches: solver.Patches        # world space, metres; values are computed at their centroids
    patch_size_m: float | None     # what `patches` was cut with (None: the mesh's own triangles)
    on_own_mesh: bool              # the patches are the mesh's own faces: results go on obj.data
    topology: tuple                # (vertices, polygons, loops) the results are indexed by
    patch_polygon: np.ndarray      # (P,) the evaluated mesh's polygon each patch lies in
    patch_vertices: np.ndarray     # (P, 3) evaluated vertex indices of the parent triangle
    local_from_world: np.ndarray   # (4, 4) world metres -> the receiver's local Blender units
    reflectance: float = 0.0
    file_stem: str = ""
    optics: dict = field(default_factory=dict)  # material keys beyond reflectance (optics_keys_of)


@dataclass
class GridInput:
    """Measurement points: the vertices of a grid object, with their normals (world, metres)."""

    name: str
    points: np.ndarray             # (G, 3)
    normals: np.ndarray            # (G, 3) unit
    file_stem: str = ""


def usable(corners: np.ndarray) -> np.ndarray:
    """Triangles with a finite, non-zero area (the solver's own criterion, see solver/core/mesh.py)."""
    _, _, area = triangle_geometry(corners)
    longest2 = np.max([((corners[:, (k + 1) % 3] - corners[:, k]) ** 2).sum(-1) for k in range(3)], 0)
    with np.errstate(invalid="ignore"):
        return np.isfinite(corners).all((1, 2)) & (2 * area > DEGENERATE_REL * longest2)


def receiver_input(ob, depsgraph, m_per_unit) -> ReceiverInput:
    g = read_geometry(ob, depsgraph, m_per_unit)
    keep = usable(g.vertices[g.triangles])
    if not keep.any():
        raise SolverError(f"{ob.name}: no face with a non-zero area")
    uv = g.uv[keep] if g.uv is not None else None
    mesh = Mesh(g.vertices, g.triangles[keep], uv, ob.name)
    size = ob.hemilux.patch_size * m_per_unit
    size = size if size > 0 else None
    patches = solver.make_patches(mesh, size)
    tri = np.nonzero(keep)[0][patches.parent]          # evaluated loop triangle of each patch
    on_own = (ob.type == "MESH" and g.triangles_only and bool(keep.all())
              and len(patches) == len(g.triangles)
              and g.topology == mesh_topology(ob.data))
    return ReceiverInput(ob.name, mesh, patches, size, on_own, g.topology, g.tri_polygon[tri],
                         g.triangles[tri], g.local_from_world, reflectance_of(ob),
                         optics=optics_keys_of(ob))


def solid(ob, depsgraph, m_per_unit, warnings) -> Mesh:
    """An emitter's or occluder's evaluated mesh, cleaned by the solver (changes named in warnings)."""
    g = read_geometry(ob, depsgraph, m_per_unit)
    mesh, report = solver.mesh_from_arrays(g.vertices, g.triangles, name=ob.name)
    if report.changed:
        warnings.append(f"{ob.name}: {report}")
    return mesh


def _material(ob):
    mat = ob.active_material if ob.type in MESH_LIKE else None
    if mat is None and getattr(ob, "material_slots", None):
        mat = next((s.material for s in ob.material_slots if s.material is not None), None)
    return mat


def reflectance_of(ob, warnings=None) -> float:
    """The object's diffuse reflectance: its own override, else the linear luminance of its first
    material's base colour (compat.reflectance) times the share a Principled BSDF leaves diffuse
    (principled_keys: 1 without Metallic or Transmission), clipped to the solver's [0, 0.99]."""
    hx = ob.hemilux
    if hx.reflectance_source == "CUSTOM":
        return float(hx.reflectance)
    mat = _material(ob)
    rho, colour = compat.reflectance(mat)
    if warnings is not None and not colour.exact:
        warnings.append(f"{ob.name}: reflectance {rho:.2f} from {colour.source} (a stand-in: "
                        f"set it by hand to be sure)")
    rho = float(min(max(rho, 0.0), 0.99))
    p = principled_inputs(mat)
    return rho if p is None else principled_keys(rho, *p).get("reflectance", rho)


# Principled BSDF -> the solver's material keys (docs/blender.md, "Materials beyond Lambert")
TRANSMISSION_SOCKETS = ("Transmission Weight", "Transmission")  # 4.0+ / 3.x
CLEAR_ROUGHNESS = 0.1  # at or below: a clear pane (regular transmission); above: diffuse (opal)


def principled_inputs(material):
    """(metallic, roughness, transmission) of the Principled BSDF feeding the material's output,
    or None (another shader, no nodes, no material). Unlinked socket values only (a texture
    driving one is read at its socket's value)."""
    if material is None or not compat.uses_nodes(material):
        return None
    shader = compat.surface_shader(material)
    if shader is None or shader.bl_idname != "ShaderNodeBsdfPrincipled":
        return None
    trans = next((shader.inputs[k] for k in TRANSMISSION_SOCKETS if k in shader.inputs), None)
    return (float(shader.inputs["Metallic"].default_value), float(shader.inputs["Roughness"].default_value),
            float(trans.default_value) if trans is not None else 0.0)


def spread_of_roughness(roughness: float) -> float:
    """The semi-specular lobe's standard deviation (degrees) for a Principled Roughness r: GGX alpha
    = r^2 (Burley 2012, "Physically-Based Shading at Disney", as Blender uses it); at small alpha
    GGX and Beckmann agree (Walter et al. 2007), whose facet slopes have an RMS of alpha / sqrt(2)
    per axis; the reflected direction turns twice the normal: sigma = 2 atan(alpha / sqrt(2))."""
    alpha = float(roughness) ** 2
    return math.degrees(2.0 * math.atan(alpha / math.sqrt(2.0)))


def principled_keys(rho_base: float, metallic: float, roughness: float, transmission: float) -> dict:
    """The material keys of a Principled BSDF whose base colour has luminance rho_base: the metallic
    share m is a mirror (specular = m rho_base) with the spread of the roughness (spread_of_roughness;
    rougher than materials.MAX_SPREAD_DEG: diffuse instead); of the rest, the transmission share t
    transmits rho_base, straight through (transmittance_regular) up to CLEAR_ROUGHNESS, diffusely
    (transmittance) above; the remainder (1 - m)(1 - t) rho_base is the diffuse reflectance. The
    dielectric's specular coat and IOR are not mapped (set them by hand: the override)."""
    m, t = min(max(metallic, 0.0), 1.0), min(max(transmission, 0.0), 1.0)
    keys = {"reflectance": (1.0 - m) * (1.0 - t) * rho_base}
    spread = spread_of_roughness(roughness)
    if m > 0:
        if spread <= MAX_SPREAD_DEG:
            keys["specular"], keys["spread_deg"] = m * rho_base, round(spread, 4)
        else:
            keys["reflectance"] += m * rho_base
    if t > 0 and m < 1:
        key = "transmittance_regular" if roughness <= CLEAR_ROUGHNESS else "transmittance"
        keys[key] = (1.0 - m) * t * rho_base
    return keys


def optics_keys_of(ob) -> dict:
    """The object's material keys beyond `reflectance` (empty: a Lambertian surface, as before):
    its own override (hemilux.optics_source CUSTOM), else its Principled BSDF's (principled_keys)."""
    hx = ob.hemilux
    if hx.optics_source == "CUSTOM":
        keys = {"specular": hx.specular, "spread_deg": hx.spread_deg, "transmittance": hx.transmittance,
                "transmittance_regular": hx.transmittance_regular}
        return {k: float(v) for k, v in keys.items() if v > 0}
    mat = _material(ob)
    p = principled_inputs(mat)
    if p is None:
        return {}
    rho = float(min(max(compat.reflectance(mat)[0], 0.0), 0.99))
    keys = principled_keys(rho, *p)
    keys.pop("reflectance")
    return {k: v for k, v in keys.items() if v > 0 and not (k == "spread_deg" and "specular" not in keys)}


def grid_input(ob, depsgraph, m_per_unit) -> GridInput:
    """A grid object's evaluated vertices; normals: the vertex normals when it has faces, else the
    object's local +Z. Results go on its vertices, so modifiers must keep the vertex count."""
    if ob.type != "MESH":
        raise SolverError(f"{ob.name}: a grid must be a mesh object (its vertices are the points)")
    ev = ob.evaluated_get(depsgraph)
    me = ev.to_mesh()
    try:
        n = len(me.vertices)
        co = np.empty(n * 3, np.float64)
        me.vertices.foreach_get("co", co)
        nrm = np.empty(n * 3, np.float64)
        me.vertices.foreach_get("normal", nrm)
        has_faces = len(me.polygons) > 0
        world = np.array(ev.matrix_world, dtype=np.float64)
    finally:
        ev.to_mesh_clear()
    if n == 0:
        raise SolverError(f"{ob.name}: the grid has no vertices")
    if n != len(ob.data.vertices):
        raise SolverError(f"{ob.name}: its modifiers change the vertex count; apply them first")
    m3 = world[:3, :3]
    pts = (co.reshape(-1, 3) @ m3.T + world[:3, 3]) * m_per_unit
    local = nrm.reshape(-1, 3) if has_faces else np.tile([0.0, 0.0, 1.0], (n, 1))
    normals = local @ np.linalg.inv(m3)                 # normals transform by the inverse transpose
    normals /= np.maximum(np.linalg.norm(normals, axis=1), 1e-300)[:, None]
    return GridInput(ob.name, pts, normals)
