"""The extension registers and unregisters cleanly, and its roles come from the selection."""
import pytest

bpy = pytest.importorskip("bpy")
import addon_utils  # noqa: E402  (bpy's module, importable once bpy is)

from addon_scenes import MODULE, plane  # noqa: E402

CLASSES = ("HEMILUX_OT_compute", "HEMILUX_OT_set_roles", "HEMILUX_OT_cancel", "HEMILUX_OT_recolour",
           "VIEW3D_PT_hemilux", "VIEW3D_PT_hemilux_results", "VIEW3D_PT_hemilux_legend")
PROPS = ((bpy.types.Object, "hemilux"), (bpy.types.Scene, "hemilux"), (bpy.types.WindowManager, "hemilux"))


def _raise(ex):
    raise ex


def _registered():
    return ([hasattr(bpy.types, c) for c in CLASSES] + [hasattr(t, a) for t, a in PROPS])


def test_enabled_after_install(extension):
    assert MODULE in bpy.context.preferences.addons
    assert all(_registered())
    assert extension.addon.cli._handles, "the `hemilux` command line is registered"


def test_disable_and_enable_again(extension):
    for _ in range(2):
        addon_utils.disable(MODULE, default_set=True, handle_error=_raise)
        assert not any(_registered())
        assert MODULE not in bpy.context.preferences.addons
        addon_utils.enable(MODULE, default_set=True, handle_error=_raise)
        assert all(_registered())
    cli = __import__(MODULE + ".addon.cli", fromlist=["_handles"])
    assert len(cli._handles) == 1, "one command-line registration, not one per enable"


def test_role_properties_survive_disable(extension, tmp_path):
    ob = plane("Desk", 1.0)
    ob.hemilux.role, ob.hemilux.patch_size = "RECEIVER", 0.05
    path = str(tmp_path / "roles.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    ob = bpy.data.objects["Desk"]
    assert (ob.hemilux.role, round(ob.hemilux.patch_size, 6)) == ("RECEIVER", 0.05)


def test_set_roles_from_selection():
    desk, wall, lamp = plane("Desk", 1.0), plane("Wall", 1.0), plane("Lamp", 0.1, (0, 0, 1))
    old, occ = plane("Old receiver", 1.0), plane("Shade", 0.2, (0, 0, 1.2))
    old.hemilux.role, occ.hemilux.role = "RECEIVER", "OCCLUDER"
    desk.hemilux.role = "EMITTER"  # it was the lamp before
    bpy.ops.object.select_all(action="DESELECT")
    for ob in (desk, wall, lamp):
        ob.select_set(True)
    bpy.context.view_layer.objects.active = lamp
    assert bpy.ops.hemilux.set_roles() == {"FINISHED"}
    roles = {ob.name: ob.hemilux.role for ob in bpy.data.objects}
    assert roles == {"Lamp": "EMITTER", "Desk": "RECEIVER", "Wall": "RECEIVER",
                     "Old receiver": "NONE", "Shade": "OCCLUDER"}


def test_set_roles_needs_an_active_object():
    plane("Desk", 1.0)
    bpy.context.view_layer.objects.active = None
    with pytest.raises(RuntimeError, match="lamp last"):
        bpy.ops.hemilux.set_roles()


ICONS = set(bpy.types.UILayout.bl_rna.functions["label"].parameters["icon"].enum_items.keys())


class Layout:
    """Stands in for UILayout (none exists in background mode): records what the panels draw and
    checks that every property, operator and icon they name exists."""

    def __init__(self, log):
        self.log = log

    @staticmethod
    def _icon(kw):
        assert kw.get("icon", "NONE") in ICONS, f"no icon {kw['icon']!r}"

    def __getattr__(self, name):  # row(), column(), box(), split(), grid_flow(), separator(), ...
        return lambda *a, **k: Layout(self.log)

    def __setattr__(self, name, value):  # scale_y, enabled, active, use_property_split, ...
        object.__setattr__(self, name, value)

    def prop(self, data, name, **kw):
        assert name in data.bl_rna.properties, f"{type(data).__name__} has no property {name!r}"
        self._icon(kw)
        self.log.append(("prop", name))

    def operator(self, idname, **kw):
        group, op = idname.split(".")
        assert hasattr(getattr(bpy.ops, group), op) and getattr(getattr(bpy.ops, group), op).get_rna_type()
        self._icon(kw)
        self.log.append(("operator", idname))
        return Layout(self.log)

    def label(self, text="", **kw):
        self._icon(kw)
        self.log.append(("label", text))

    def progress(self, factor=0.0, text="", **kw):
        assert 0.0 <= factor <= 1.0
        self.log.append(("progress", text))


def draw_all(extension):
    ui = extension.addon.ui
    log = []
    for cls in ui.CLASSES:
        panel = type("P", (), {"layout": Layout(log)})()
        cls.draw(panel, bpy.context)
    return log


def test_panels_draw_in_every_state(extension):
    from addon_scenes import square_over_desk

    log = draw_all(extension)  # empty scene
    assert ("label", "Not computed yet") in log and ("operator", "hemilux.compute") in log
    lamp, desk = square_over_desk()
    bpy.context.view_layer.objects.active = lamp
    assert ("prop", "flux") in draw_all(extension)
    bpy.ops.hemilux.compute()
    log = draw_all(extension)
    labels = [t for kind, t in log if kind == "label"]
    assert "Desk" in labels and "U0" in labels and any(t.endswith(" W/m2") for t in labels)  # table, legend
    rt = bpy.context.window_manager.hemilux
    rt.running, rt.progress, rt.status = True, 0.4, "Illuminance: 20 of 50 points"
    try:
        log = draw_all(extension)
        assert ("progress", "Illuminance: 20 of 50 points") in log and ("operator", "hemilux.cancel") in log
        assert ("operator", "hemilux.compute") not in log
    finally:
        rt.running = False
