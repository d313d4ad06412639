"""Properties: the role of each object, the scene's settings and results, the running job's state.

    Object.hemilux         role, flux, patch size; on a result copy, the receiver it shows
    Scene.hemilux          method, resolution, unit, colour scale, output folder, ...
    Scene.hemilux.results  what the last computation gave (saved with the .blend)
    WindowManager.hemilux  progress of a running computation (runtime only, not part of the scene)
"""
import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty,
                       FloatVectorProperty, IntProperty, PointerProperty, StringProperty)

from ..solver import METHODS
from . import compat
from .colour import COLOUR_MAPS

ROLES = [
    ("NONE", "None", "Not part of the computation"),
    ("EMITTER", "Emitter", "The lamp: its surface emits the flux, and it shadows itself"),
    ("RECEIVER", "Receiver", "Illuminance is computed on this surface, on the side its normals face"),
    ("OCCLUDER", "Occluder", "Casts shadows (a housing, a shade) and reflects, but gets no result"),
    ("GRID", "Grid", "Measurement points at its vertices (normals from its faces, else its local +Z): "
                     "measured, never blocking"),
]
SCENE_ROLES = {"EMITTER": "emitter", "RECEIVER": "receiver", "OCCLUDER": "occluder"}

_METHOD_TEXT = {
    "auto": ("Automatic", "Let the solver choose from the lamp's shape and the distances"),
    "analytic": ("Analytic", "Exact polygon form factors, but no shadows at all: neither the lamp's "
                             "own nor the occluders'"),
    "hemicube": ("Hemicube", "Hemicube with a z-buffer at each receiver point (Cohen & Greenberg)"),
    "focused": ("Focused", "One image plane aimed at the lamp at each receiver point; hemicubes "
                           "close to the lamp"),
    "paper": ("Paper", "The seed paper's unweighted pixel ratio, to reproduce it (biased)"),
    "hybrid": ("Hybrid", "Exact form factor of each lamp triangle times its visible fraction from "
                         "the z-buffer (Baum et al.)"),
}
METHOD_ITEMS = [(m, *_METHOD_TEXT.get(m, (m.title(), ""))) for m in METHODS]
UNITS = [("LUX", "lux", "Illuminance in lux; lamp flux in lumens"),
         ("W_M2", "W/m\u00b2", "Irradiance in W/m\u00b2; lamp flux in watts")]
UNIT_TEXT = {"LUX": "lux", "W_M2": "W/m2"}            # as the solver and the files spell them
ATTRIBUTE = {"LUX": "illuminance_lux", "W_M2": "irradiance_w_m2"}
# the direct and indirect parts: <base>_direct_<unit>, <base>_indirect_<unit>
PART_ATTRIBUTES = {"LUX": ("illuminance_direct_lux", "illuminance_indirect_lux"),
                   "W_M2": ("irradiance_direct_w_m2", "irradiance_indirect_w_m2")}
_BLEND_RELATIVE = compat.BLEND_RELATIVE_PATH  # "//" paths: an option 4.2 does not know


class HemiluxObjectProps(bpy.types.PropertyGroup):
    role: EnumProperty(name="Role", items=ROLES, default="NONE")
    flux: FloatProperty(name="Flux", description="The lamp's flux, leaving its surface",
                        default=1000.0, min=0.0, soft_max=100000.0)
    flux_unit: EnumProperty(name="Flux unit", items=[("LM", "lm", "Lumens (gives lux)"),
                                                     ("W", "W", "Watts (gives W/m\u00b2)")],
                            default="LM")
    patch_size: FloatProperty(
        name="Patch size", subtype="DISTANCE", unit="LENGTH", default=0.1, min=0.0, soft_max=10.0,
        description="Receiver: the longest patch edge; results are computed at the centre of each "
                    "patch. 0 uses the mesh's own triangles")
    emitter_patch_size: FloatProperty(
        name="Lamp patch size", subtype="DISTANCE", unit="LENGTH", default=0.0, min=0.0, soft_max=1.0,
        description="Lamp: cut its triangles into patches no longer than this; 0 uses its own "
                    "triangles")
    reflectance_source: EnumProperty(
        name="Reflectance", default="MATERIAL",
        items=[("MATERIAL", "From Material", "The linear luminance of the material's base colour "
                                             "(Principled or Diffuse BSDF; 0.8 without a material)"),
               ("CUSTOM", "Custom", "The value set here")])
    reflectance: FloatProperty(name="Reflectance value", default=0.5, min=0.0, max=0.99,
                               subtype="FACTOR", description="Diffuse reflectance (used with "
                                                             "Interreflections)")
    # materials beyond Lambert (issue 21; scene_io.optics_keys_of, docs/blender.md)
    optics_source: EnumProperty(
        name="Optics", default="MATERIAL",
        items=[("MATERIAL", "From Material", "Principled BSDF: Metallic with Roughness -> a mirror and its "
                                             "spread, Transmission with Roughness -> regular or diffuse "
                                             "transmittance (none for other shaders)"),
               ("CUSTOM", "Custom", "The values set here (0: none)")])
    specular: FloatProperty(name="Specular", default=0.0, min=0.0, max=1.0, subtype="FACTOR",
                            description="Mirror reflectance of the front side")
    spread_deg: FloatProperty(name="Spread", default=0.0, min=0.0, max=45.0,
                              description="Semi-specular lobe, standard deviation in degrees (0: a perfect mirror)")
    transmittance: FloatProperty(name="Diffuse transmittance", default=0.0, min=0.0, max=1.0, subtype="FACTOR",
                                 description="Light leaving the far side diffusely (an opal cover)")
    transmittance_regular: FloatProperty(name="Regular transmittance", default=0.0, min=0.0, max=1.0,
                                         subtype="FACTOR",
                                         description="Light passing straight through (a clear pane)")
    result_of: PointerProperty(name="Result of", type=bpy.types.Object,
                               description="On a result copy made by hemilux: the receiver it shows")


class HemiluxLegendRow(bpy.types.PropertyGroup):
    value: FloatProperty()
    colour: FloatVectorProperty(subtype="COLOR_GAMMA", size=3, min=0.0, max=1.0)


class HemiluxReceiverResult(bpy.types.PropertyGroup):
    # `name` (built in) holds the receiver's name at compute time
    receiver: PointerProperty(type=bpy.types.Object)
    display: PointerProperty(type=bpy.types.Object, description="The object holding the attributes")
    patches: IntProperty()
    minimum: FloatProperty()
    mean: FloatProperty()
    maximum: FloatProperty()
    u0: FloatProperty(description="Uniformity: minimum / mean")
    files: StringProperty(description="Files written, separated by ';'")


class HemiluxFluxRow(bpy.types.PropertyGroup):
    # `name`: the object; flux absorbed by it
    flux: FloatProperty()


class HemiluxPhotometry(bpy.types.PropertyGroup):
    valid: BoolProperty(default=False)
    emitter: StringProperty()
    efficiency: FloatProperty(description="Flux out / flux emitted")
    max_intensity: FloatProperty(description="cd (W/sr with a flux in watts)")
    intensity_unit: StringProperty()
    beam_angle: FloatProperty(default=-1.0, description="Degrees, C0-C180 plane; -1: undefined")
    ugr_crosswise: FloatProperty(default=-1.0, description="UGR, room 4H x 8H, 70/50/20, crosswise; -1: none")
    ugr_endwise: FloatProperty(default=-1.0, description="UGR, room 4H x 8H, 70/50/20, endwise; -1: none")
    files: StringProperty(description="Files written, separated by ';'")


class HemiluxResults(bpy.types.PropertyGroup):
    valid: BoolProperty(default=False)
    scene_solve: BoolProperty(default=False, description="Solved as a scene (several emitters, "
                                                         "grids or interreflections)")
    flux_unit: StringProperty()
    emitted_flux: FloatProperty()
    escaped_flux: FloatProperty()
    residual_flux: FloatProperty()
    balance_error: FloatProperty()
    iterations: IntProperty()
    converged: BoolProperty()
    light_output_ratio: FloatProperty(default=-1.0, description="-1 when there is no luminaire")
    absorbed: CollectionProperty(type=HemiluxFluxRow)
    error_rms: FloatProperty(default=-1.0, description="Estimated relative RMS error; -1: not estimated")
    error_max: FloatProperty(default=-1.0)
    error_method: StringProperty()
    unit: StringProperty()
    attribute: StringProperty()
    method: StringProperty()
    resolution: IntProperty()
    emitter: StringProperty()
    escape_fraction: FloatProperty(default=-1.0, description="-1 when not computed")
    seconds: FloatProperty()
    output_dir: StringProperty(subtype="DIR_PATH", options=_BLEND_RELATIVE)
    scale_lo: FloatProperty()
    scale_hi: FloatProperty()
    scale_type: StringProperty()
    colour_map: StringProperty()
    receivers: CollectionProperty(type=HemiluxReceiverResult)
    legend: CollectionProperty(type=HemiluxLegendRow)


class HemiluxSceneProps(bpy.types.PropertyGroup):
    method: EnumProperty(name="Method", items=METHOD_ITEMS, default=METHODS[0])
    resolution: IntProperty(name="Resolution", default=0, min=0, max=4096,
                            description="Hemicube or image-plane resolution in pixels (8 to 4096); "
                                        "0 lets the solver choose")
    unit: EnumProperty(name="Unit", items=UNITS, default="LUX")
    compute_escape: BoolProperty(name="Escape efficiency", default=True,
                                 description="Also compute the fraction of the lamp's flux that "
                                             "escapes its own shape (slower)")
    escape_resolution: IntProperty(name="Escape resolution", default=32, min=8, max=4096,
                                   description="Hemicube resolution for the escape efficiency")
    escape_samples: IntProperty(name="Escape samples", default=500, min=0, max=1000000,
                                description="Points spread evenly over the lamp's surface for the "
                                            "escape efficiency; 0 uses every patch")
    scale_mode: EnumProperty(name="Scale", items=[
        ("AUTO", "Automatic", "From the smallest to the largest value computed"),
        ("FIXED", "Fixed", "From Minimum to Maximum")], default="AUTO")
    scale_min: FloatProperty(name="Minimum", default=0.0, soft_min=0.0)
    scale_max: FloatProperty(name="Maximum", default=1000.0, soft_min=0.0)
    scale_type: EnumProperty(name="Scale type", items=[
        ("LINEAR", "Linear", "Colours evenly spaced in value"),
        ("LOG", "Log", "Colours evenly spaced in log(value)")], default="LINEAR")
    colour_map: EnumProperty(name="Colours", default="RAINBOW",
                             items=[(k, v[0], v[1]) for k, v in COLOUR_MAPS.items()])
    write_files: BoolProperty(name="Write files", default=True,
                              description="Write an EXR lightmap, a PNG preview and a CSV per receiver")
    output_folder: StringProperty(
        name="Output folder", subtype="DIR_PATH", default="//hemilux/", options=_BLEND_RELATIVE,
        description="Where the files go; // is the .blend file's folder (a temporary folder while "
                    "the file is unsaved)")
    lightmap_size: IntProperty(name="Lightmap size", default=256, min=16, max=8192,
                               description="Width and height of the EXR lightmaps, in pixels")
    picture_size: IntProperty(name="Picture size", default=1200, min=300, max=10000,
                              description="Long side of the plan views and value charts (PNG), in pixels; "
                                          "they print 190 mm long")
    interreflections: BoolProperty(
        name="Interreflections", default=False,
        description="Light reflected between the surfaces (radiosity, reflectances from the "
                    "objects); off: direct light only")
    tolerance: FloatProperty(
        name="Tolerance", default=0.005, min=1e-4, max=0.5, precision=4, step=0.1,
        description="Target relative RMS error of the direct light: Automatic picks the method "
                    "and resolution that meet it (a resolution set by hand is used as is)")
    photometry_c_step: FloatProperty(name="C step", default=5.0, min=0.5, max=90.0,
                                     description="Photometry: C angle step in degrees (divides 360)")
    photometry_gamma_step: FloatProperty(name="Gamma step", default=2.5, min=0.5, max=90.0,
                                         description="Photometry: gamma angle step in degrees "
                                                     "(divides 180)")
    photometry_resolution: IntProperty(name="Photometry resolution", default=0, min=0, max=4096,
                                       description="Photometry: pixels across the lamp per view "
                                                   "(8 to 4096); 0: the solver's default (128)")
    results: PointerProperty(type=HemiluxResults)
    photometry: PointerProperty(type=HemiluxPhotometry)


class HemiluxRuntime(bpy.types.PropertyGroup):
    running: BoolProperty(default=False)
    cancel_requested: BoolProperty(default=False)
    progress: FloatProperty(name="Progress", subtype="FACTOR", min=0.0, max=1.0)
    status: StringProperty()


CLASSES = (HemiluxObjectProps, HemiluxLegendRow, HemiluxReceiverResult, HemiluxFluxRow,
           HemiluxPhotometry, HemiluxResults,
           HemiluxSceneProps, HemiluxRuntime)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Object.hemilux = PointerProperty(type=HemiluxObjectProps)
    bpy.types.Scene.hemilux = PointerProperty(type=HemiluxSceneProps)
    bpy.types.WindowManager.hemilux = PointerProperty(type=HemiluxRuntime)


def unregister():
    del bpy.types.WindowManager.hemilux
    del bpy.types.Scene.hemilux
    del bpy.types.Object.hemilux
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
