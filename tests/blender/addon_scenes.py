"""Scene builders, reference values and scene snapshots for the add-on tests (bpy needed)."""
import tempfile

import bpy
import numpy as np

MODULE = "bl_ext.user_default.hemilux"
_OUT = tempfile.TemporaryDirectory(prefix="hemilux-test-out-")  # removed when the tests end


def plane(name, size, location=(0, 0, 0), rotation=(0, 0, 0)):
    """Blender's plane primitive (one quad, UVs over [0, 1]^2, u = x/size + 1/2, v = y/size + 1/2)."""
    bpy.ops.mesh.primitive_plane_add(size=size, location=location, rotation=rotation)
    ob = bpy.context.active_object
    ob.name = ob.data.name = name
    return ob


def square_over_desk(a=0.2, c=0.5, desk=1.0, patch=0.3, unit=1.0):
    """A one-sided square lamp of side a facing down, c above the centre of a desk (all lengths
    in metres, modelled in Blender units of `unit` metres). Flux a^2 W: exitance 1 W/m^2, so the
    irradiance is the form factor. Returns (lamp, desk)."""
    k = 1.0 / unit
    scene = bpy.context.scene
    scene.unit_settings.system = "METRIC"
    scene.unit_settings.scale_length = unit
    lamp = plane("Lamp", a * k, (0, 0, c * k), (np.pi, 0, 0))
    rec = plane("Desk", desk * k)
    lamp.hemilux.role, lamp.hemilux.flux, lamp.hemilux.flux_unit = "EMITTER", a * a, "W"
    rec.hemilux.role, rec.hemilux.patch_size = "RECEIVER", patch * k
    s = scene.hemilux
    s.unit, s.method, s.compute_escape, s.lightmap_size = "W_M2", "analytic", False, 64
    s.output_folder = tempfile.mkdtemp(dir=_OUT.name)
    return lamp, rec


def f_corner(x, y, c):
    """Form factor from a point to a parallel rectangle [0, x] x [0, y] at distance c, one corner
    above the point (Modest, Radiative Heat Transfer, configuration 10); odd in x and in y."""
    a, b = x / c, y / c
    sa, sb = np.sqrt(1 + a * a), np.sqrt(1 + b * b)
    return (a / sa * np.arctan(b / sa) + b / sb * np.arctan(a / sb)) / (2 * np.pi)


def f_rectangle(points, x1, x2, y1, y2, c):
    """Form factor from upward-facing points (N, 3) at z = 0 to the rectangle [x1, x2] x [y1, y2]
    at height c facing down."""
    px, py = points[:, 0], points[:, 1]
    return (f_corner(x2 - px, y2 - py, c) - f_corner(x1 - px, y2 - py, c)
            - f_corner(x2 - px, y1 - py, c) + f_corner(x1 - px, y1 - py, c))


def attribute(mesh, name):
    a = mesh.attributes[name]
    v = np.empty(len(a.data), np.float32)
    a.data.foreach_get("value", v)
    return v.astype(np.float64)


def face_centres(ob):
    """World-space centres of the object's faces (metres when the scene unit is 1 m)."""
    mesh = ob.data
    c = np.empty(len(mesh.polygons) * 3, np.float32)
    mesh.polygons.foreach_get("center", c)
    m = np.array(ob.matrix_world)
    return c.reshape(-1, 3).astype(np.float64) @ m[:3, :3].T + m[:3, 3]


def snapshot():
    """Everything a computation could change, as plain data (for 'the scene is as before')."""
    def rna(struct):
        out = {}
        for p in struct.bl_rna.properties:
            if p.identifier == "rna_type":
                continue
            v = getattr(struct, p.identifier)
            if p.type == "POINTER":
                out[p.identifier] = rna(v) if isinstance(v, bpy.types.PropertyGroup) else getattr(v, "name", None)
            elif p.type == "COLLECTION":
                out[p.identifier] = [rna(x) for x in v]
            elif getattr(p, "is_array", False):
                out[p.identifier] = tuple(v)
            else:
                out[p.identifier] = v
        return out

    def mesh_state(me):
        attrs = {}
        for a in me.attributes:
            n = len(a.data) * {"FLOAT_COLOR": 4, "FLOAT_VECTOR": 3, "FLOAT2": 2, "INT32_2D": 2}.get(a.data_type, 1)
            if a.data_type in {"FLOAT", "FLOAT_COLOR", "FLOAT_VECTOR", "FLOAT2"}:
                v = np.empty(n, np.float32)
                a.data.foreach_get("color" if a.data_type == "FLOAT_COLOR" else
                                   "vector" if a.data_type in {"FLOAT_VECTOR", "FLOAT2"} else "value", v)
                attrs[a.name] = (a.domain, a.data_type, v.tobytes())
            else:
                attrs[a.name] = (a.domain, a.data_type, n)
        return {"attributes": attrs, "active_colour": getattr(me.color_attributes.active_color, "name", None)}

    scene = bpy.context.scene
    return {
        "objects": {ob.name: {"type": ob.type, "data": getattr(ob.data, "name", None),
                              "parent": getattr(ob.parent, "name", None), "hidden": ob.hide_get(),
                              "matrix": tuple(map(tuple, ob.matrix_world)), "hemilux": rna(ob.hemilux),
                              "collections": sorted(c.name for c in ob.users_collection)}
                    for ob in bpy.data.objects},
        "meshes": {me.name: mesh_state(me) for me in bpy.data.meshes},
        "images": sorted(im.name for im in bpy.data.images),
        "scene": rna(scene.hemilux),
    }
