"""An IES file hemilux writes, read by Blender's Cycles IES texture on a point light and baked on a
plane below, gives the far-field illuminance hemilux predicts for that plane (issue 10).

Table: I = 1000 + 600 sin g cos C + 300 sin g sin C + 400 cos g cd (a test distribution whose
terms point along +x, +y and -z), made bilateral (about C0-C180), so its 600 sin g cos C term
makes +x four times brighter than -x at the horizon: a C0 pointing the wrong way would show up as a
factor of up to 4. Blender's IES frame is the mirror image of Type C as hemilux and Radiance read
it (C0 = the light's -Y, C90 = -X: gamma = acos(-z), C = atan2(x, y) + pi in Cycles' svm_node_ies,
blender/blender intern/cycles/kernel/svm/ies.h): rotating the light by +90 degrees about z puts
C0 on +x, and a bilateral table is unchanged by the remaining mirror. Normalisation (Cycles'
intern/cycles/util/ies.cpp): a 1 W point light of radius 0 gives I = cd x 1.00010 / 177.83 W/sr;
the DIFFUSE / DIRECT bake of a white receiver is E / pi. A zero-radius point light has no sampling
noise. Measured: baked / predicted = 0.9995 ... 1.0006 over the 25 points (Blender interpolates
the table cubically, hemilux bilinearly; at 5 x 2.5 degrees they differ by < 0.1 %); tolerance
0.5 %.
"""
import sys

import bpy
import numpy as np

from addon_scenes import MODULE  # noqa: F401  (the conftest's scene reset needs the extension)

ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))

import peers  # noqa: E402  (the Cycles bake helpers of the benchmark)

from solver.formats.ies import FILE_GENERATION_SIMULATION, ies_text  # noqa: E402
from solver.solves.photometry import PhotometryResult, far_field_irradiance, symmetrise  # noqa: E402


def _table():
    c, g = np.arange(0, 360, 5.0), np.arange(0, 181, 2.5)
    cc, gg = np.meshgrid(np.radians(c), np.radians(g), indexing="ij")
    i = 1000 + 600 * np.sin(gg) * np.cos(cc) + 300 * np.sin(gg) * np.sin(cc) + 400 * np.cos(gg)
    return c, g, symmetrise(i, c, "bilateral")


def _bake(text, points):
    sc = bpy.context.scene
    sc.render.engine = "CYCLES"
    cy = sc.cycles
    cy.device, cy.samples, cy.use_adaptive_sampling, cy.use_denoising = "CPU", 4, False, False
    cy.max_bounces = cy.diffuse_bounces = 0
    cy.light_sampling_threshold = 0.0
    world = bpy.data.worlds.new("black")
    peers._node_tree(world).nodes["Background"].inputs["Strength"].default_value = 0.0
    sc.world = world
    light = bpy.data.lights.new("ies", "POINT")
    light.energy, light.shadow_soft_size, light.use_nodes = 1.0, 0.0, True
    nt = light.node_tree
    ies = nt.nodes.new("ShaderNodeTexIES")
    ies.mode = "INTERNAL"
    ies.ies = bpy.data.texts.new("lamp.ies")
    ies.ies.from_string(text)
    nt.links.new(ies.outputs["Fac"], nt.nodes["Emission"].inputs["Strength"])
    lamp = bpy.data.objects.new("ies", light)
    lamp.rotation_euler = (0.0, 0.0, np.pi / 2)  # C0 -> +x
    sc.collection.objects.link(lamp)
    normals = np.tile([0.0, 0.0, 1.0], (len(points), 1))
    rv, rt, vid, _ = peers._receiver_mesh(points, normals, "auto", 0.01)
    me = peers._bpy_mesh(bpy, "plane", rv, rt)
    mat = bpy.data.materials.new("white")
    mnt = peers._node_tree(mat)
    mnt.nodes.clear()
    diffuse = mnt.nodes.new("ShaderNodeBsdfDiffuse")
    diffuse.inputs["Color"].default_value = (1, 1, 1, 1)
    mnt.links.new(diffuse.outputs["BSDF"], mnt.nodes.new("ShaderNodeOutputMaterial").inputs["Surface"])
    me.materials.append(mat)
    me.color_attributes.active_color = me.color_attributes.new("E", "FLOAT_COLOR", "POINT")
    rec = bpy.data.objects.new("plane", me)
    sc.collection.objects.link(rec)
    for flag in ("visible_diffuse", "visible_glossy", "visible_transmission", "visible_volume_scatter",
                 "visible_shadow"):
        setattr(rec, flag, False)
    bpy.context.view_layer.objects.active = rec
    for ob in sc.objects:
        ob.select_set(ob is rec)
    bake = sc.render.bake
    bake.target, bake.use_pass_direct, bake.use_pass_indirect, bake.use_pass_color = "VERTEX_COLORS", True, False, False
    assert bpy.ops.object.bake(type="DIFFUSE", pass_filter={"DIRECT"}, target="VERTEX_COLORS",
                               use_clear=True, margin=0) == {"FINISHED"}
    col = np.empty(len(me.vertices) * 4, dtype=np.float32)
    me.color_attributes["E"].data.foreach_get("color", col)
    return col.reshape(-1, 4)[vid, :3].astype(np.float64).mean(1)


def test_cycles_ies_texture_matches_far_field():
    c, g, table = _table()
    text = ies_text(c, g, table, "bilateral", keywords={"TEST": "t", "TESTLAB": "t", "ISSUEDATE": "2026-12-15",
                                                       "MANUFAC": "t"})
    xs = np.array([-3.0, -1.5, 0.0, 1.5, 3.0])
    points = np.array([[x, y, -2.0] for x in xs for y in xs])  # a plane 2 m below the light
    res = PhotometryResult(c, g, table, "cd", 0.0, 0.0, 0.0, 0.0, (0.0, 0.0), None, 5.0, 2.5, "bilateral",
                           [0.0, 0.0, 0.0], None, [0.0, 0.0, 0.0])
    predicted = far_field_irradiance(res, points, np.tile([0.0, 0.0, 1.0], (len(points), 1)))
    baked_lux = np.pi * _bake(text, points) * 177.83 / FILE_GENERATION_SIMULATION
    ratio = baked_lux / predicted
    assert np.abs(ratio - 1).max() < 0.005, np.round(ratio, 4)
    # +x is brighter than -x, as the table says (a mirrored C0 would swap them)
    assert baked_lux[20] > 1.5 * baked_lux[0]
