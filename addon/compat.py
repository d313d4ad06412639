"""Where Blender 4.2 LTS and 5.0 differ, the one place that knows it (tests/blender/test_compat.py
runs every helper on both versions; `make test` runs them on 4.2.23 and 5.0.1).

Differences found by dumping the RNA of both versions and by trying each behaviour
(4.2.23 -> 5.0.1):

* Materials: `bpy.data.materials.new()` has `use_nodes` False and no node tree in 4.2; in 5.0 it
  comes with a Principled BSDF tree, and `Material.use_nodes` is deprecated (always True, setting it
  does nothing, any access warns; to be removed in 6.0, Blender PR #141278). A 4.2 material with
  nodes off renders its `diffuse_color`; 5.0 converts it on load into a frame "Versioning: Use
  Nodes was removed" with a Cycles output fed by a Diffuse BSDF of that colour and an EEVEE output
  fed by a Principled BSDF, while the old tree (if any) stays in the file but is no longer the
  Cycles output. So: never touch `use_nodes` on 5.0, and always read the shader that feeds the
  active *Cycles* output, never the first Principled BSDF found.
* `mesh.attributes.domain_size()` exists in 5.0 only; the attribute group's type is
  `AttributeGroup` in 4.2 and `AttributeGroupMesh` in 5.0 (do not test isinstance against either).
* Images: `ImageFormatSettings.media_type` is new in 5.0 and limits `file_format`: 'OPEN_EXR' only
  with 'IMAGE', 'OPEN_EXR_MULTILAYER' only with 'MULTI_LAYER_IMAGE' (4.2 offers both formats at
  once); `Image.save()` gained `save_copy` in 5.0. A float image made with `is_data=True` saves
  exact values in both (`save()` and `save_render()`).
* Bundled Python modules: in module mode (pip bpy) Blender's OpenImageIO is importable only after
  `bpy.utils.expose_bundled_modules()`, new in 5.0; the 4.2 wheel ships no OpenImageIO Python
  module at all, so EXR files need the OpenEXR wheel there (the Blender binaries have OIIO on
  sys.path in both versions).
* Lights: `exposure`, `normalize`, `temperature` and `use_temperature` are new in 5.0.
* Properties: the option 'PATH_SUPPORTS_BLEND_RELATIVE' (from 4.5) is unknown to 4.2.
* Not different (checked): the extension tool `bl_pkg/cli/blender_ext.py` (the same sub-commands
  and build options, the same files in the zip), `bpy.ops.extensions.package_install_files`
  (the same parameters), `register_cli_command`, `UILayout.progress`, attribute and colour
  attribute creation, `foreach_get/foreach_set`.
"""
from __future__ import annotations

from dataclasses import dataclass

import bpy

# Materials always use nodes from 5.0 (PR #141278); the only version test in the add-on.
NODES_ALWAYS = bpy.app.version >= (5, 0, 0)

# Luminance of linear Rec.709 RGB (ITU-R BT.709-6, item 3.2), Blender's working space in both
# versions. Fixed numbers, not Blender's colour management: its Y row differs between 4.2.23
# (.212674 .715151 .072175) and 5.0.1 (.212639 .715169 .072193), and a reflectance must not
# depend on the Blender version.
LUMINANCE_RGB = (0.2126, 0.7152, 0.0722)
# The base colour of an object without a material (4.2 shades it with a 0.8 grey diffuse, 5.0 with
# a Principled BSDF of base colour 0.8: Cycles DIFFUSE/COLOR bakes of 0.8 and 0.77).
DEFAULT_COLOUR = (0.8, 0.8, 0.8)

# StringProperty options for paths that may be "//"-relative: 4.5+ wants them declared (it warns
# otherwise), 4.2 does not know the option.
BLEND_RELATIVE_PATH = ({"PATH_SUPPORTS_BLEND_RELATIVE"}
                       if "is_path_supports_blend_relative" in bpy.types.Property.bl_rna.properties else set())

_DOMAIN_ITEMS = {"POINT": "vertices", "EDGE": "edges", "FACE": "polygons", "CORNER": "loops"}
_SHADER_COLOUR = {"ShaderNodeBsdfPrincipled": "Base Color", "ShaderNodeBsdfDiffuse": "Color"}


# --- materials -------------------------------------------------------------------------------

def uses_nodes(material) -> bool:
    """True when the material renders from its node tree (always in 5.0; 4.2: `use_nodes`)."""
    if material.node_tree is None:
        return False
    return True if NODES_ALWAYS else bool(material.use_nodes)


def ensure_nodes(material):
    """The material's node tree, turning nodes on in 4.2 (which creates a Principled BSDF and an
    output for a new material); 5.0 is left alone (no deprecated `use_nodes`)."""
    if not NODES_ALWAYS and not material.use_nodes:
        material.use_nodes = True
    return material.node_tree


def new_material(name: str, rgb=(0.8, 0.8, 0.8)):
    """A new material whose Principled BSDF has this linear base colour, the same on both versions."""
    material = bpy.data.materials.new(name)
    material.diffuse_color = (*rgb, 1.0)  # the viewport colour, kept consistent
    principled = surface_shader(material, tree=ensure_nodes(material))
    principled.inputs["Base Color"].default_value = (*rgb, 1.0)
    return material


def surface_shader(material, tree=None):
    """The node linked to the Surface input of the active Cycles output, or None."""
    tree = tree or material.node_tree
    out = tree.get_output_node("CYCLES") if tree is not None else None
    if out is None or not out.inputs["Surface"].is_linked:
        return None
    return out.inputs["Surface"].links[0].from_node


@dataclass(frozen=True)
class BaseColour:
    """A material's diffuse base colour, linear Rec.709, and where it was read."""

    rgb: tuple            # (r, g, b), scene linear
    source: str           # "Principled BSDF", "Diffuse BSDF", "RGB node", "viewport colour (nodes
                          # off)", "no material", "no surface shader", "unsupported shader ..."
    exact: bool = True    # False: rgb is a stand-in (the viewport colour, or the unused value of a
                          # socket that a texture drives); warn, or evaluate `node` yourself
    node: object = None   # the texture (or other node) driving the colour, or the unsupported shader


def base_colour(material) -> BaseColour:
    """What the material's diffuse colour renders as in Cycles, on 4.2 and 5.0 alike: the colour
    input of the Principled (Base Color) or Diffuse BSDF feeding the active Cycles output, followed
    through an RGB node. The colour as set: Metallic, Transmission and Coat are not looked at."""
    if material is None:
        return BaseColour(DEFAULT_COLOUR, "no material")
    if not uses_nodes(material):
        return BaseColour(tuple(material.diffuse_color[:3]), "viewport colour (nodes off)")
    shader = surface_shader(material)
    if shader is None or shader.bl_idname not in _SHADER_COLOUR:
        kind = "no surface shader" if shader is None else f"unsupported shader {shader.bl_idname}"
        return BaseColour(tuple(material.diffuse_color[:3]), kind, False, shader)
    socket = shader.inputs[_SHADER_COLOUR[shader.bl_idname]]
    source = shader.bl_label
    if socket.is_linked:
        node = socket.links[0].from_node
        if node.bl_idname != "ShaderNodeRGB":
            return BaseColour(tuple(socket.default_value[:3]), source, False, node)
        socket, source = node.outputs[0], "RGB node"
    return BaseColour(tuple(socket.default_value[:3]), source)


def luminance(rgb) -> float:
    """Y of linear Rec.709 RGB (ITU-R BT.709-6)."""
    return sum(c * k for c, k in zip(rgb, LUMINANCE_RGB))


def reflectance(material) -> tuple[float, BaseColour]:
    """The diffuse reflectance the material implies: the luminance of its base colour (linear),
    with the BaseColour it came from (its `exact` and `source` say how far to trust it)."""
    colour = base_colour(material)
    return luminance(colour.rgb), colour


# --- meshes, images, lights ------------------------------------------------------------------

def domain_size(mesh, domain: str) -> int:
    """Elements of a mesh domain ('POINT', 'EDGE', 'FACE', 'CORNER'); `attributes.domain_size`
    is 5.0 only."""
    return len(getattr(mesh, _DOMAIN_ITEMS[domain]))


def set_exr_format(settings, multilayer: bool = False, depth: str = "32", codec: str = "ZIP") -> None:
    """Make ImageFormatSettings (render output, bake, save_render) write float EXR."""
    if "media_type" in settings.bl_rna.properties:  # 5.0: the media type limits the formats
        settings.media_type = "MULTI_LAYER_IMAGE" if multilayer else "IMAGE"
    settings.file_format = "OPEN_EXR_MULTILAYER" if multilayer else "OPEN_EXR"
    settings.color_depth, settings.exr_codec = depth, codec


def light_power_w(light) -> float:
    """A Blender light's power in watts: energy x 2^exposure (exposure exists from 5.0). A light
    whose power is not normalised by its size (5.0 `normalize` off) is refused."""
    if not getattr(light, "normalize", True):
        raise ValueError(f"{light.name}: turn the light's Normalize option on")
    return float(light.energy) * 2.0 ** float(getattr(light, "exposure", 0.0))


def expose_bundled_modules() -> None:
    """Make Blender's bundled OpenImageIO (and OpenColorIO, MaterialX, ...) importable under pip
    bpy 5.0; nothing to do on 4.2 (none shipped) or in a Blender binary (already on sys.path)."""
    expose = getattr(bpy.utils, "expose_bundled_modules", None)
    if expose is not None:
        expose()
