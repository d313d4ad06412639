"""Write the bundled .blend scenes, roles set, ready for Compute Illuminance or the batch command.

    make blend-scenes        (= .venv-bpy42/bin/python blend_scenes/make_blend_scenes.py)

It must run with the oldest Blender the extension supports, bpy 4.2 (the .venv-bpy42 environment
that `make test` creates from requirements-bpy42.txt): Blender 4.2 cannot read a .blend saved by
5.0 ("not a blend file"), while 5.0 reads 4.2's files. It refuses any other version. The committed
files were written by 4.2.23; tests/blender/test_blend_files.py checks that each says 4.2 and opens.

spiral_desk.blend  a spiral CFL (1200 lm) with its ballast housing (occluder), 0.5 m above the
                   centre of a 1.0 x 0.6 m desk (receiver, 5 cm patches)
stick_room.blend   a 3U stick CFL (900 lm) with its housing hanging in a 3 x 3 x 2.7 m room whose
                   floor, ceiling and four walls are receivers (25 cm patches)
luminaire.blend    the spiral CFL (900 lm) with its ballast (rho 0.5) in a conical reflector (rho 0.8),
                   no room: the energy balance's light output ratio; Interreflections on
                   (blend_scenes/luminaire/luminaire.toml, the same meshes)
downlight.blend    the spiral CFL in a faceted aluminium paraboloid (specular 0.85, diffuse 0.05,
                   spread 3 degrees: a Principled BSDF, Metallic with Roughness), from
                   blend_scenes/downlight/downlight.toml
covered_lamp.blend the spiral CFL in an opal globe (transmittance 0.5, reflectance 0.45: Transmission
                   with Roughness 0.5), from blend_scenes/covered_lamp/covered_lamp.toml
office.blend       two spiral CFLs (900 lm each) over a desk (0.3) in a 4 x 3 x 2.8 m room (ceiling
                   0.7, walls 0.5, floor 0.2) with a 0.75 m workplane grid; Interreflections on
                   (blend_scenes/office/office.toml, the same meshes and points)
tests/blender/materials_4_2.blend
                   materials as 4.2 stores them (nodes off with and without a tree, Principled,
                   RGB node, texture, Diffuse, Emission), for addon/compat.py's tests: 5.0
                   converts the nodes-off ones on load

The lamp meshes come from solver/core/lamps.py (metres, lamp axis z, base up). Files are saved
compressed; each is well under 1 MB.
"""
from __future__ import annotations

import os
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path[:0] = [ROOT, os.path.join(ROOT, "tools")]
_TMP = tempfile.TemporaryDirectory(prefix="hemilux-scenes-")
os.environ.setdefault("BLENDER_USER_RESOURCES", os.path.join(_TMP.name, "blender"))  # before bpy

import bpy  # noqa: E402

from blender_cli import install_extension  # noqa: E402
from solver.core import lamps  # noqa: E402


def mesh_object(name, vertices, faces, uv=None, collection=None, smooth=False):
    """A new object with a mesh of `faces` (a list of vertex-index sequences, any sizes);
    uv: per face corner (sum of face sizes, 2), in face order."""
    mesh = bpy.data.meshes.new(name)
    sizes = np.array([len(f) for f in faces])
    mesh.vertices.add(len(vertices))
    mesh.loops.add(int(sizes.sum()))
    mesh.polygons.add(len(faces))
    mesh.vertices.foreach_set("co", np.asarray(vertices, np.float32).ravel())
    mesh.polygons.foreach_set("loop_start", np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int32))
    mesh.loops.foreach_set("vertex_index", np.concatenate([np.asarray(f) for f in faces]).astype(np.int32))
    mesh.update(calc_edges=True)
    if uv is not None:
        mesh.uv_layers.new(name="UVMap").data.foreach_set("uv", np.asarray(uv, np.float32).ravel())
    if smooth:
        mesh.polygons.foreach_set("use_smooth", np.ones(len(faces), bool))
    mesh.validate()
    ob = bpy.data.objects.new(name, mesh)
    (collection or bpy.context.scene.collection).objects.link(ob)
    return ob


def solver_mesh_object(name, m, location, collection=None):
    ob = mesh_object(name, m.vertices, m.triangles.tolist(), collection=collection, smooth=True)
    ob.location = location
    return ob


def rectangle(name, origin, edge_u, edge_v, patch_size, collection=None):
    """A one-quad receiver: corners origin, +u, +u+v, +v (normal u x v), UVs over [0, 1]^2."""
    o, u, v = (np.asarray(x, float) for x in (origin, edge_u, edge_v))
    ob = mesh_object(name, [o, o + u, o + u + v, o + v], [(0, 1, 2, 3)],
                     uv=[(0, 0), (1, 0), (1, 1), (0, 1)], collection=collection)
    ob.hemilux.role = "RECEIVER"
    ob.hemilux.patch_size = patch_size
    return ob


def lamp_with_housing(lamp_mesh, name, centre, flux_lm, collection):
    lamp = solver_mesh_object(name, lamp_mesh, centre, collection)
    lamp.hemilux.role = "EMITTER"
    lamp.hemilux.flux, lamp.hemilux.flux_unit = flux_lm, "LM"
    housing = solver_mesh_object(name + " housing", lamps.ballast_housing(lamp_mesh.vertices[:, 2].max()),
                                 centre, collection)
    housing.hemilux.role = "OCCLUDER"
    return lamp


def new_scene(label):
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.name = label
    scene.unit_settings.system = "METRIC"
    scene.unit_settings.scale_length = 1.0
    s = scene.hemilux
    s.method = "auto"
    s.unit = "LUX"
    s.compute_escape = True
    s.lightmap_size = 256
    coll = bpy.data.collections.new(label)
    scene.collection.children.link(coll)
    return scene, coll


def camera(location, target):
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    bpy.context.scene.collection.objects.link(cam)
    cam.location = location
    d = np.asarray(target, float) - np.asarray(location, float)
    from mathutils import Vector
    cam.rotation_euler = Vector(d).to_track_quat("-Z", "Y").to_euler()
    bpy.context.scene.camera = cam


OUT_DIR = HERE


def save(name, folder=None):
    path = os.path.join(folder or OUT_DIR, name)
    bpy.ops.wm.save_as_mainfile(filepath=path, compress=True)
    print(f"{path}: {os.path.getsize(path) / 1e6:.2f} MB")


def spiral_desk():
    scene, coll = new_scene("spiral_desk")
    scene.hemilux.output_folder = "//spiral_desk_hemilux/"
    desk_z = 0.75
    lamp_with_housing(lamps.spiral_cfl(), "Spiral CFL", (0.0, 0.0, desk_z + 0.5), 1200.0, coll)
    rectangle("Desk", (-0.5, -0.3, desk_z), (1.0, 0, 0), (0, 0.6, 0), 0.05, coll)
    camera((1.2, -1.4, 1.9), (0.0, 0.0, desk_z + 0.1))
    save("spiral_desk.blend")


def stick_room():
    scene, coll = new_scene("stick_room")
    scene.hemilux.output_folder = "//stick_room_hemilux/"
    w, d, h, p = 3.0, 3.0, 2.7, 0.25
    lamp = lamps.stick_3u()
    top = lamp.vertices[:, 2].max() + 0.040  # the housing's top
    lamp_with_housing(lamp, "3U CFL", (0.0, 0.0, h - 0.45 - top), 900.0, coll)
    x0, y0 = -w / 2, -d / 2
    # each rectangle's normal (edge_u x edge_v) points into the room
    rectangle("Floor", (x0, y0, 0), (w, 0, 0), (0, d, 0), p, coll)
    rectangle("Ceiling", (x0, y0, h), (0, d, 0), (w, 0, 0), p, coll)
    rectangle("Wall South", (x0, y0, 0), (0, 0, h), (w, 0, 0), p, coll)
    rectangle("Wall North", (x0, -y0, 0), (w, 0, 0), (0, 0, h), p, coll)
    rectangle("Wall West", (x0, y0, 0), (0, d, 0), (0, 0, h), p, coll)
    rectangle("Wall East", (-x0, y0, 0), (0, 0, h), (0, d, 0), p, coll)
    camera((1.3, -1.3, 1.6), (-0.5, 0.5, 1.0))
    save("stick_room.blend")


def grey_material(rho):
    """A Principled BSDF of grey base colour rho: its linear luminance, the add-on's default
    reflectance, is rho (the BT.709 weights sum to 1)."""
    name = f"Grey {rho:g}"
    m = bpy.data.materials.get(name)
    if m is None:
        m = bpy.data.materials.new(name)
        m.use_nodes = True  # 4.2: creates the Principled BSDF and the output
        m.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (rho, rho, rho, 1.0)
        m.diffuse_color = (rho, rho, rho, 1.0)
    return m


def principled_material(name, keys):
    """A Principled BSDF that the add-on maps back onto these scene-file keys (addon/scene_io.py
    principled_keys, inverted): a mirror (specular, spread_deg, reflectance) as Metallic with the
    Roughness of its spread; a cover (transmittance or transmittance_regular, reflectance) as
    Transmission, Roughness 0.5 (diffuse) or 0 (regular). Base colour: the grey of the total."""
    import math
    rho_d, spec = float(keys.get("reflectance", 0.0)), float(keys.get("specular", 0.0))
    t_d, t_r = float(keys.get("transmittance", 0.0)), float(keys.get("transmittance_regular", 0.0))
    if spec > 0 and (t_d or t_r):
        raise SystemExit(f"{name}: a metal that transmits has no Principled mapping")
    rho = rho_d + spec + t_d + t_r
    m = bpy.data.materials.new(name)
    m.use_nodes = True
    p = m.node_tree.nodes["Principled BSDF"]
    p.inputs["Base Color"].default_value = (rho, rho, rho, 1.0)
    m.diffuse_color = (rho, rho, rho, 1.0)
    if spec > 0:
        alpha = math.sqrt(2.0) * math.tan(math.radians(float(keys.get("spread_deg", 0.0))) / 2.0)
        p.inputs["Metallic"].default_value = spec / rho
        p.inputs["Roughness"].default_value = math.sqrt(alpha)
    else:
        p.inputs["Transmission Weight"].default_value = (t_d + t_r) / rho
        p.inputs["Roughness"].default_value = 0.0 if t_r else 0.5
    return m


OPTICS_KEYS = ("specular", "spread_deg", "transmittance", "transmittance_regular")


def scene_file_objects(folder, toml_name, coll):
    """The objects and grids of a scene file (solver/formats/scenefile.py's format), as Blender
    objects with the same meshes, roles, fluxes, patch sizes and reflectances (as materials; an
    emitter without one gets a custom 0, as the file's default)."""
    import tomllib

    from solver.formats.meshio import read_mesh, read_points_csv
    with open(os.path.join(folder, toml_name), "rb") as f:
        doc = tomllib.load(f)
    unit = doc.get("unit", "m")
    for o in doc.get("object", []):
        m = read_mesh(os.path.join(folder, o["mesh"]), unit)
        ob = solver_mesh_object(o["name"], m, (0.0, 0.0, 0.0), coll)
        hx = ob.hemilux
        hx.role = o["role"].upper()
        hx.patch_size = float(o.get("patch_size", 0.0))
        if "flux_lm" in o:
            hx.flux, hx.flux_unit = float(o["flux_lm"]), "LM"
        rho = float(o.get("reflectance", 0.0))
        if any(k in o for k in OPTICS_KEYS):
            ob.data.materials.append(principled_material(o["name"] + " optics", o))
        elif rho > 0:
            ob.data.materials.append(grey_material(rho))
        else:
            hx.reflectance_source, hx.reflectance = "CUSTOM", 0.0
    for g in doc.get("grid", []):
        pts, normals = read_points_csv(os.path.join(folder, g["points"]), unit)
        if not np.allclose(normals, [0.0, 0.0, 1.0]):
            raise SystemExit(f"{g['name']}: a grid object without faces measures along +Z only")
        mesh = bpy.data.meshes.new(g["name"])
        mesh.from_pydata(pts.tolist(), [], [])  # vertices only: the measurement points
        ob = bpy.data.objects.new(g["name"], mesh)
        coll.objects.link(ob)
        ob.hemilux.role = "GRID"
    bpy.context.scene.hemilux.interreflections = True


def luminaire():
    scene, coll = new_scene("luminaire")
    scene.hemilux.output_folder = "//luminaire_hemilux/"
    scene.hemilux.compute_escape = False
    scene_file_objects(os.path.join(HERE, "luminaire"), "luminaire.toml", coll)
    camera((0.5, -0.5, 0.2), (0.0, 0.0, 0.0))
    save("luminaire.blend")


def optics_scene(name, camera_at):
    """The two luminaires with mirrors and covers (issue 21), from their scene files."""
    scene, coll = new_scene(name)
    scene.hemilux.output_folder = f"//{name}_hemilux/"
    scene.hemilux.compute_escape = False
    scene_file_objects(os.path.join(HERE, name), f"{name}.toml", coll)
    camera(camera_at, (0.0, 0.0, 0.0))
    save(f"{name}.blend")


def office():
    scene, coll = new_scene("office")
    scene.hemilux.output_folder = "//office_hemilux/"
    scene.hemilux.compute_escape = False
    scene_file_objects(os.path.join(HERE, "office"), "office.toml", coll)
    camera((3.6, -0.4, 2.2), (1.5, 1.5, 0.8))
    save("office.blend")


# name: (base colour set in the tree, viewport colour, how the material is built); the expected
# colours are restated in tests/blender/test_compat.py
LEGACY_MATERIALS = {
    "Nodes off": (None, (0.8, 0.2, 0.1), "nodes off"),
    "Nodes off, tree kept": ((0.1, 0.5, 0.9), (0.3, 0.3, 0.3), "nodes off"),
    "Principled": ((0.2, 0.4, 0.6), (0.8, 0.8, 0.8), "principled"),
    "RGB node": ((0.9, 0.9, 0.9), (0.8, 0.8, 0.8), "rgb"),
    "Texture": ((0.6, 0.6, 0.6), (0.5, 0.5, 0.5), "texture"),
    "Diffuse BSDF": ((0.7, 0.6, 0.5), (0.8, 0.8, 0.8), "diffuse"),
    "Emission": (None, (0.4, 0.4, 0.4), "emission"),
}


def legacy_materials():
    """tests/blender/materials_4_2.blend: one material per case, built the 4.2 way (use_nodes)."""
    bpy.ops.wm.read_homefile(use_empty=True)
    for name, (base, viewport, kind) in LEGACY_MATERIALS.items():
        m = bpy.data.materials.new(name)
        m.use_fake_user = True
        m.diffuse_color = (*viewport, 1.0)
        if base is None and kind == "nodes off":
            continue                                     # never had a tree
        m.use_nodes = True                               # 4.2: creates Principled BSDF + output
        nodes, links = m.node_tree.nodes, m.node_tree.links
        principled = nodes["Principled BSDF"]
        out = nodes["Material Output"]
        if base is not None:
            principled.inputs["Base Color"].default_value = (*base, 1.0)
        if kind == "nodes off":
            m.use_nodes = False                          # the tree stays in the file, unused
        elif kind == "rgb":
            rgb = nodes.new("ShaderNodeRGB")
            rgb.outputs[0].default_value = (0.05, 0.5, 0.25, 1.0)
            links.new(rgb.outputs[0], principled.inputs["Base Color"])
        elif kind == "texture":
            links.new(nodes.new("ShaderNodeTexImage").outputs["Color"], principled.inputs["Base Color"])
        elif kind in ("diffuse", "emission"):
            nodes.remove(principled)
            shader = nodes.new("ShaderNodeBsdfDiffuse" if kind == "diffuse" else "ShaderNodeEmission")
            if kind == "diffuse":
                shader.inputs["Color"].default_value = (*base, 1.0)
            links.new(shader.outputs[0], out.inputs["Surface"])
    save("materials_4_2.blend", os.path.join(ROOT, "tests", "blender") if OUT_DIR == HERE else None)


def main(argv=None):
    global OUT_DIR
    import argparse

    p = argparse.ArgumentParser(prog="make_blend_scenes.py", description=__doc__.split("\n")[0])
    p.add_argument("--out-dir", help="write every file here instead of their places in the repository")
    a = p.parse_args(argv)
    if bpy.app.version[:2] != (4, 2):
        print(f"error: bpy {bpy.app.version_string} writes files that Blender 4.2 cannot open; "
              f"run this with bpy 4.2 (make blend-scenes)", file=sys.stderr)
        return 2
    if a.out_dir:
        OUT_DIR = os.path.abspath(a.out_dir)
        os.makedirs(OUT_DIR, exist_ok=True)
    # Object.hemilux and Scene.hemilux come from the extension, built from this checkout and
    # installed in a temporary user folder; the .blend files store them as plain ID properties.
    install_extension(os.path.join(_TMP.name, "dist"))
    spiral_desk()
    stick_room()
    luminaire()
    office()
    optics_scene("downlight", (0.5, -0.5, -0.3))
    optics_scene("covered_lamp", (0.4, -0.4, 0.1))
    legacy_materials()
    return 0


if __name__ == "__main__":
    sys.exit(main())
