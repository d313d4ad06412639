"""addon/compat.py, on the Blender of this environment (`make test` runs this file on 4.2.23 and 5.0.1).

The references are independent of compat.py:
* materials_4_2.blend (written by blend_scenes/make_blend_scenes.py with bpy 4.2) holds materials
  the way 4.2 stores them, with the colours listed in EXPECTED. 5.0 converts the nodes-off ones on
  load; both versions must read the colour that renders.
* Cycles itself: a DIFFUSE bake with only the COLOR pass writes the diffuse albedo Cycles shades
  with. For a Diffuse BSDF (and 4.2's nodes-off materials) that is the colour itself; for a Principled
  BSDF with Roughness 0 it is Base Color x (1 - F0), F0 = ((IOR - 1) / (IOR + 1))^2 = 0.04 at the
  default IOR 1.5 (Fresnel at normal incidence; the dielectric layer takes F0 of the light). The bake
  stores float32 vertex colours: tolerance 1e-5.
* Blender's own colour management for the luminance weights: its Y row of linear Rec.709 -> XYZ
  (4.2.23: .212674 .715151 .072175; 5.0.1: .212639 .715169 .072193) is within 1e-4 of BT.709's
  .2126 .7152 .0722, which compat uses on every version.
"""
import warnings

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
import mathutils  # noqa: E402  (after bpy)

from addon_scenes import plane  # noqa: E402

FIXTURE = __import__("pathlib").Path(__file__).with_name("materials_4_2.blend")
F0 = ((1.5 - 1) / (1.5 + 1)) ** 2
# material: (colour that renders, exact); the colours make_blend_scenes.py set
EXPECTED = {
    "Nodes off": ((0.8, 0.2, 0.1), True),              # no tree: diffuse_color
    "Nodes off, tree kept": ((0.3, 0.3, 0.3), True),   # diffuse_color, not the unused tree's 0.1 0.5 0.9
    "Principled": ((0.2, 0.4, 0.6), True),
    "RGB node": ((0.05, 0.5, 0.25), True),             # the RGB node's colour, not the socket's 0.9
    "Texture": ((0.6, 0.6, 0.6), False),               # a texture drives it: the socket's value, flagged
    "Diffuse BSDF": ((0.7, 0.6, 0.5), True),
    "Emission": ((0.4, 0.4, 0.4), False),              # no diffuse shader: the viewport colour, flagged
}


@pytest.fixture
def compat(extension):
    return extension.addon.compat


@pytest.fixture
def legacy(extension):
    bpy.ops.wm.open_mainfile(filepath=str(FIXTURE))
    assert tuple(bpy.data.version[:2]) == (4, 2)
    return bpy.data.materials


def _no_use_nodes_warning(record):
    return [str(w.message) for w in record if "use_nodes" in str(w.message)] == []


def test_legacy_materials(compat, legacy):
    assert sorted(m.name for m in legacy) == sorted(EXPECTED)
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        got = {m.name: compat.base_colour(m) for m in legacy}
    assert _no_use_nodes_warning(record), "compat must not touch the deprecated Material.use_nodes"
    for name, (rgb, exact) in EXPECTED.items():
        np.testing.assert_allclose(got[name].rgb, rgb, atol=1e-6, err_msg=name)  # float32 storage
        assert got[name].exact is exact, (name, got[name])
    assert got["Texture"].node.bl_idname == "ShaderNodeTexImage"
    assert got["Emission"].node.bl_idname == "ShaderNodeEmission"


def _bake_diffuse_colour(ob):
    """Cycles' diffuse albedo of the object's material: a DIFFUSE bake, COLOR pass, into a float
    colour attribute (no image node needed, so nodes-off materials bake too)."""
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 1
    scene.cycles.device = "CPU"
    attr = ob.data.color_attributes.new("bake", "FLOAT_COLOR", "CORNER")
    ob.data.color_attributes.active_color = attr
    bpy.ops.object.select_all(action="DESELECT")
    ob.select_set(True)
    bpy.context.view_layer.objects.active = ob
    assert bpy.ops.object.bake(type="DIFFUSE", pass_filter={"COLOR"}, target="VERTEX_COLORS") == {"FINISHED"}
    v = np.empty(len(attr.data) * 4, np.float32)
    attr.data.foreach_get("color", v)
    ob.data.color_attributes.remove(attr)
    return v.reshape(-1, 4)[:, :3].astype(np.float64)


@pytest.mark.parametrize("name", [n for n, (_, exact) in EXPECTED.items() if exact])
def test_base_colour_is_what_cycles_renders(compat, legacy, name):
    material = legacy[name]
    ob = plane("Patch", 1.0)
    ob.data.materials.append(material)
    colour = compat.base_colour(material)
    factor = 1.0
    if colour.source in ("Principled BSDF", "RGB node"):  # specular layer: closed form at roughness 0
        compat.surface_shader(material).inputs["Roughness"].default_value = 0.0
        factor = 1 - F0
    baked = _bake_diffuse_colour(ob)
    np.testing.assert_allclose(baked, np.tile(np.multiply(colour.rgb, factor), (len(baked), 1)), atol=1e-5)


def test_new_material(compat):
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        m = compat.new_material("Grey card", (0.18, 0.18, 0.18))
        colour = compat.base_colour(m)
        assert compat.uses_nodes(m)
    assert _no_use_nodes_warning(record)
    assert colour.source == "Principled BSDF" and colour.exact
    np.testing.assert_allclose(colour.rgb, (0.18, 0.18, 0.18), atol=1e-6)


def test_no_material(compat):
    colour = compat.base_colour(None)
    assert colour.rgb == (0.8, 0.8, 0.8) and colour.exact


def test_luminance_weights_match_blender_colour_management(compat):
    y_row = [mathutils.Color(c).from_scene_linear_to_xyz_d65()[1] for c in ((1, 0, 0), (0, 1, 0), (0, 0, 1))]
    np.testing.assert_allclose(compat.LUMINANCE_RGB, y_row, atol=1e-4)
    assert sum(compat.LUMINANCE_RGB) == pytest.approx(1.0, abs=1e-12)  # white reflects as white


def test_reflectance(compat, legacy):
    rho, colour = compat.reflectance(legacy["Principled"])
    assert rho == pytest.approx(0.2126 * 0.2 + 0.7152 * 0.4 + 0.0722 * 0.6, abs=1e-6)
    assert colour.exact
    rho, colour = compat.reflectance(legacy["Nodes off"])
    assert rho == pytest.approx(0.2126 * 0.8 + 0.7152 * 0.2 + 0.0722 * 0.1, abs=1e-6)


def test_ensure_nodes_on_a_nodes_off_material(compat, legacy):
    m = legacy["Nodes off, tree kept"]
    tree = compat.ensure_nodes(m)
    assert tree is not None and compat.uses_nodes(m)
    shader = compat.surface_shader(m)
    assert shader is not None and shader.bl_idname in ("ShaderNodeBsdfPrincipled", "ShaderNodeBsdfDiffuse")


def test_domain_size(compat):
    ob = plane("Grid", 1.0)
    bpy.ops.object.modifier_add(type="SUBSURF")
    bpy.ops.object.modifier_apply(modifier=ob.modifiers[0].name)
    mesh = ob.data
    sizes = {d: len(mesh.attributes.new(f"a_{d}", "FLOAT", d).data) for d in ("POINT", "EDGE", "FACE", "CORNER")}
    assert sizes == {"POINT": 9, "EDGE": 12, "FACE": 4, "CORNER": 16}  # one subdivision of a quad
    assert {d: compat.domain_size(mesh, d) for d in sizes} == sizes
    if hasattr(mesh.attributes, "domain_size"):  # 5.0: Blender's own count agrees
        assert {d: mesh.attributes.domain_size(d) for d in sizes} == sizes


@pytest.mark.parametrize("multilayer", [False, True])
def test_set_exr_format(compat, multilayer):
    settings = bpy.context.scene.render.image_settings
    compat.set_exr_format(settings, multilayer=multilayer)
    assert settings.file_format == ("OPEN_EXR_MULTILAYER" if multilayer else "OPEN_EXR")
    assert (settings.color_depth, settings.exr_codec) == ("32", "ZIP")


def test_save_render_writes_exact_floats(compat, tmp_path):
    OpenEXR = pytest.importorskip("OpenEXR")
    values = np.array([0, 0.5, 2, 5000, 1e-3, 10, 100, 1], np.float32)  # sRGB encoding would change them
    image = bpy.data.images.new("Lux", 4, 2, alpha=True, float_buffer=True, is_data=True)
    image.pixels.foreach_set(np.column_stack([values, values, values, np.ones(8, np.float32)]).ravel())
    compat.set_exr_format(bpy.context.scene.render.image_settings)
    path = str(tmp_path / "lux.exr")
    image.save_render(path, scene=bpy.context.scene)
    with OpenEXR.File(path, separate_channels=True) as f:
        red = np.asarray(f.channels()["R"].pixels)
    np.testing.assert_array_equal(np.flipud(red).ravel(), values)  # Blender's row 0 is the bottom


def test_light_power(compat):
    light = bpy.data.lights.new("Bulb", "POINT")
    light.energy = 100.0
    expected = 100.0
    if hasattr(light, "exposure"):  # 5.0: power x 2^exposure (Blender manual, Light Objects)
        light.exposure = 1.5
        expected = 100.0 * 2 ** 1.5
    assert compat.light_power_w(light) == pytest.approx(expected, rel=1e-6)
    if hasattr(light, "normalize"):
        light.normalize = False
        with pytest.raises(ValueError, match="Normalize"):
            compat.light_power_w(light)


def test_blend_relative_path_option(compat, extension):
    prop = bpy.context.scene.hemilux.bl_rna.properties["output_folder"]
    if "is_path_supports_blend_relative" in prop.bl_rna.properties:
        assert prop.is_path_supports_blend_relative
    else:
        assert compat.BLEND_RELATIVE_PATH == set()


def test_expose_bundled_modules(compat):
    import importlib.util

    compat.expose_bundled_modules()
    shipped = hasattr(bpy.utils, "expose_bundled_modules")  # 5.0; the 4.2 wheel has no OIIO module
    assert (importlib.util.find_spec("OpenImageIO") is not None) == shipped
