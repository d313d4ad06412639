"""The "Illuminance" tab of the 3D View's sidebar (N). Drawing only."""
import bpy

from .colour import format_value
from .ops import datasheet_available, role_objects
from .scene_io import MESH_LIKE, optics_keys_of, reflectance_of


class _Sidebar:
    """Where every hemilux panel lives: the 3D View's sidebar (N), tab "Illuminance"."""

    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Illuminance"


class VIEW3D_PT_hemilux(_Sidebar, bpy.types.Panel):
    bl_label = "Illuminance"

    def draw(self, context):
        layout = self.layout
        scene, rt = context.scene, context.window_manager.hemilux
        emitters, receivers, occluders = role_objects(scene)

        col = layout.column(align=True)
        col.operator("hemilux.set_roles", icon="RESTRICT_SELECT_OFF")
        lamp = emitters[0].name if len(emitters) == 1 else (f"{len(emitters)} lamps" if emitters else "none")
        grids = role_objects(scene, with_grids=True)[3]
        col.label(text=f"Lamp: {lamp}", icon="LIGHT")
        col.label(text=f"Receivers: {len(receivers)}   Occluders: {len(occluders)}   Grids: {len(grids)}",
                  icon="MESH_PLANE")

        ob = context.active_object
        if ob is not None and ob.type in MESH_LIKE:
            box = layout.box()
            hx = ob.hemilux
            if hx.result_of is not None:
                box.label(text=f"{ob.name}: results of {hx.result_of.name}", icon="INFO")
            else:
                box.prop(hx, "role", text=ob.name)
                if hx.role == "EMITTER":
                    row = box.row(align=True)
                    row.prop(hx, "flux")
                    row.prop(hx, "flux_unit", text="")
                    box.prop(hx, "emitter_patch_size")
                    box.operator("hemilux.export_photometry", icon="LIGHT_SPOT")
                elif hx.role == "RECEIVER":
                    box.prop(hx, "patch_size")
                if hx.role in {"EMITTER", "RECEIVER", "OCCLUDER"}:
                    row = box.row(align=True)
                    row.prop(hx, "reflectance_source", text="Reflectance")
                    if hx.reflectance_source == "CUSTOM":
                        row.prop(hx, "reflectance", text="")
                    else:
                        row.label(text=f"{reflectance_of(ob):.2f}")
                    _optics_rows(box, ob)

        if rt.running:
            layout.progress(factor=rt.progress, type="BAR", text=rt.status or "Computing")
            layout.operator("hemilux.cancel", icon="CANCEL")
        else:
            row = layout.row()
            row.scale_y = 1.5
            row.operator("hemilux.compute", icon="LIGHT_SUN")


OPTICS_LABELS = {"specular": "specular", "spread_deg": "spread \u00b0", "transmittance": "diffuse trans.",
                 "transmittance_regular": "regular trans."}


def _optics_rows(box, ob):
    """The material beyond Lambert: the values mapped from the Principled BSDF, or the override."""
    hx = ob.hemilux
    box.prop(hx, "optics_source", text="Optics")
    if hx.optics_source == "CUSTOM":
        col = box.column(align=True)
        for key in OPTICS_LABELS:
            col.prop(hx, key)
        return
    keys = optics_keys_of(ob)
    box.label(text=", ".join(f"{OPTICS_LABELS[k]} {v:.3g}" for k, v in keys.items()) if keys
              else "Lambertian (no mirror, no transmission)")


class VIEW3D_PT_hemilux_settings(_Sidebar, bpy.types.Panel):
    bl_label = "Settings"
    bl_parent_id = "VIEW3D_PT_hemilux"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        s = context.scene.hemilux
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.enabled = not context.window_manager.hemilux.running
        col = layout.column()
        col.prop(s, "method")
        col.prop(s, "resolution")
        col.prop(s, "unit")
        col.prop(s, "tolerance")
        col.prop(s, "interreflections")
        col.separator()
        col.prop(s, "compute_escape")
        sub = col.column()
        sub.active = s.compute_escape
        sub.prop(s, "escape_resolution", text="Resolution")
        sub.prop(s, "escape_samples", text="Samples")
        col.separator()
        col.prop(s, "photometry_c_step")
        col.prop(s, "photometry_gamma_step")
        col.prop(s, "photometry_resolution")
        col.separator()
        col.prop(s, "write_files")
        sub = col.column()
        sub.active = s.write_files
        sub.prop(s, "output_folder", text="Folder")
        sub.prop(s, "lightmap_size")
        sub.prop(s, "picture_size")


class VIEW3D_PT_hemilux_results(_Sidebar, bpy.types.Panel):
    bl_label = "Results"
    bl_parent_id = "VIEW3D_PT_hemilux"

    def draw(self, context):
        r = context.scene.hemilux.results
        layout = self.layout
        if not r.valid:
            layout.label(text="Not computed yet")
            return
        layout.label(text=f"{r.method}{f' {r.resolution}' if r.resolution else ''}, {r.seconds:.1f} s, "
                          f"in {r.unit}")
        if r.error_rms >= 0:
            layout.label(text=f"Estimated error: {r.error_rms:.2%} RMS, {r.error_max:.2%} max")
        if r.escape_fraction >= 0:
            layout.label(text=f"{r.emitter}: escape efficiency {r.escape_fraction:.1%}", icon="LIGHT")
        if r.scene_solve:
            _draw_balance(layout.box(), r)
        grid = layout.grid_flow(row_major=True, columns=5, even_columns=False, align=True)
        for head in ("Receiver", "Min", "Mean", "Max", "U0"):
            grid.label(text=head)
        for item in r.receivers:
            grid.label(text=item.name)
            for v in (item.minimum, item.mean, item.maximum):
                grid.label(text=format_value(v))
            grid.label(text=f"{item.u0:.2f}")
        if r.output_dir:
            layout.label(text=f"Files: {r.output_dir}", icon="FILE_FOLDER")
        layout.operator("hemilux.show_colours", icon="SHADING_SOLID")


def _draw_balance(box, r):
    """The energy balance of a scene solve: emitted = absorbed + escaped + residual + error."""
    u = r.flux_unit
    box.label(text=f"Energy balance ({u})", icon="LIGHT_DATA")
    col = box.column(align=True)
    col.label(text=f"Emitted: {format_value(r.emitted_flux)}")
    for row in r.absorbed:
        col.label(text=f"  absorbed by {row.name}: {format_value(row.flux)}")
    col.label(text=f"Escaped: {format_value(r.escaped_flux)}")
    col.label(text=f"Residual: {format_value(r.residual_flux)}, {r.iterations} iteration(s)"
                   f"{'' if r.converged else ' (not converged)'}")
    col.label(text=f"Balance error: {format_value(r.balance_error)}")
    if r.light_output_ratio >= 0:
        box.label(text=f"Light output ratio: {r.light_output_ratio:.1%}", icon="LIGHT_SPOT")


class VIEW3D_PT_hemilux_photometry(_Sidebar, bpy.types.Panel):
    bl_label = "Photometry"
    bl_parent_id = "VIEW3D_PT_hemilux"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        p = context.scene.hemilux.photometry
        layout = self.layout
        layout.operator("hemilux.export_photometry", icon="LIGHT_SPOT")
        if datasheet_available():
            op = layout.operator("hemilux.export_photometry", text="Export with Datasheet", icon="FILE")
            op.datasheet = True
        else:
            _draw_datasheet_howto(layout.box())
        if not p.valid:
            layout.label(text="Not exported yet")
            return
        col = layout.column(align=True)
        col.label(text=f"{p.emitter}")
        col.label(text=f"Efficiency: {p.efficiency:.1%}")
        col.label(text=f"Maximum intensity: {format_value(p.max_intensity)} {p.intensity_unit}")
        col.label(text="Beam angle: " + ("undefined" if p.beam_angle < 0 else f"{p.beam_angle:.1f}\u00b0"))
        if p.ugr_crosswise >= 0:
            col.label(text=f"UGR 4H x 8H, 70/50/20: {p.ugr_crosswise:.1f} crosswise, {p.ugr_endwise:.1f} endwise")


def _draw_datasheet_howto(box):
    """Where matplotlib cannot be imported (Blender does not bundle it): how to get the datasheet."""
    col = box.column(align=True)
    col.label(text="Datasheet (PDF): needs matplotlib", icon="INFO")
    col.label(text="Blender does not bundle it. Install it")
    col.label(text="into Blender's Python and restart:")
    col.label(text="python -m pip install matplotlib")
    col.label(text="(run with Blender's own python)")
    col.label(text="UGR table and JSON: written without it")


class VIEW3D_PT_hemilux_legend(_Sidebar, bpy.types.Panel):
    bl_label = "Legend"
    bl_parent_id = "VIEW3D_PT_hemilux"

    def draw(self, context):
        s = context.scene.hemilux
        r = s.results
        layout = self.layout
        if r.valid:
            col = layout.column(align=True)
            for row_item in r.legend:
                row = col.row(align=True)
                split = row.split(factor=0.25, align=True)
                split.prop(row_item, "colour", text="")  # a swatch (drawn, not meant to be edited)
                split.label(text=f"{format_value(row_item.value)} {r.unit}")
            col.label(text=f"{r.scale_type.lower()} scale, {r.colour_map.lower()}")
        box = layout.box()
        box.use_property_split = True
        box.use_property_decorate = False
        box.prop(s, "scale_mode")
        if s.scale_mode == "FIXED":
            col = box.column(align=True)
            col.prop(s, "scale_min")
            col.prop(s, "scale_max")
        box.prop(s, "scale_type")
        box.prop(s, "colour_map")
        box.operator("hemilux.recolour", icon="COLOR")


CLASSES = (VIEW3D_PT_hemilux, VIEW3D_PT_hemilux_settings, VIEW3D_PT_hemilux_results,
           VIEW3D_PT_hemilux_photometry, VIEW3D_PT_hemilux_legend)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
