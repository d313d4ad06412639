"""Materials beyond Lambert in the add-on (issue 21): the Principled BSDF mapped onto the solver's
material keys (scene_io.principled_keys), the per-object override, and the keys reaching the
solver's Scene. The expected values are the mapping's formulas written out here (docs/blender.md,
"Materials beyond Lambert"): base colour luminance (BT.709), GGX alpha = Roughness^2 (Burley 2012),
spread = 2 atan(alpha / sqrt(2)) in degrees. Floats from Blender sockets are float32: abs 1e-6.
A plain material (Metallic 0, Transmission 0) must map to no keys and the same reflectance as
before, so its scenes stay Lambertian (bit for bit)."""
import math

import numpy as np

import pytest

bpy = pytest.importorskip("bpy")

from addon_scenes import square_over_desk  # noqa: E402

GREY = (0.9, 0.9, 0.9)
RHO = 0.9  # luminance of GREY


def _principled(extension, name, metallic=0.0, roughness=0.5, transmission=0.0):
    compat = extension.addon.compat
    mat = compat.new_material(name, GREY)
    p = compat.surface_shader(mat)
    p.inputs["Metallic"].default_value = metallic
    p.inputs["Roughness"].default_value = roughness
    key = "Transmission Weight" if "Transmission Weight" in p.inputs else "Transmission"
    p.inputs[key].default_value = transmission
    return mat


def _desk_with(extension, mat):
    lamp, desk = square_over_desk(0.2, 0.5)
    desk.data.materials.append(mat)
    return lamp, desk


def test_metal_maps_to_a_mirror_with_its_spread(extension):
    _, desk = _desk_with(extension, _principled(extension, "Alu", metallic=1.0, roughness=0.2))
    sio = extension.addon.scene_io
    keys = sio.optics_keys_of(desk)
    spread = math.degrees(2 * math.atan(0.2 ** 2 / math.sqrt(2)))
    assert keys["specular"] == pytest.approx(RHO, abs=1e-6)
    assert keys["spread_deg"] == pytest.approx(spread, abs=1e-3)
    assert set(keys) == {"specular", "spread_deg"}
    assert sio.reflectance_of(desk) == pytest.approx(0.0, abs=1e-6)  # nothing left diffuse


def test_half_metal_splits_and_rough_metal_is_diffuse(extension):
    sio = extension.addon.scene_io
    keys = sio.principled_keys(0.8, 0.5, 0.3, 0.0)
    assert keys["specular"] == pytest.approx(0.4) and keys["reflectance"] == pytest.approx(0.4)
    rough = sio.principled_keys(0.8, 1.0, 0.95, 0.0)  # spread above 45 degrees: diffuse
    assert "specular" not in rough and rough["reflectance"] == pytest.approx(0.8)


def test_glass_and_opal(extension):
    sio = extension.addon.scene_io
    _, desk = _desk_with(extension, _principled(extension, "Glass", roughness=0.0, transmission=1.0))
    assert sio.optics_keys_of(desk) == {"transmittance_regular": pytest.approx(RHO, abs=1e-6)}
    assert sio.reflectance_of(desk) == pytest.approx(0.0, abs=1e-6)
    opal = sio.principled_keys(0.9, 0.0, 0.5, 0.6)
    assert opal["transmittance"] == pytest.approx(0.54) and opal["reflectance"] == pytest.approx(0.36)
    assert "transmittance_regular" not in opal


def test_plain_material_stays_lambertian(extension):
    _, desk = _desk_with(extension, _principled(extension, "Paint", roughness=0.5))
    sio = extension.addon.scene_io
    assert sio.optics_keys_of(desk) == {}
    assert sio.reflectance_of(desk) == extension.addon.compat.reflectance(desk.active_material)[0]
    inp = extension.addon.ops.gather(bpy.context)
    sc, _ = extension.addon.ops.solver_scene(inp)
    assert not sc.has_optics and not inp.scene_solve


def test_override_and_the_keys_reach_the_solver(extension):
    _, desk = _desk_with(extension, _principled(extension, "Alu", metallic=1.0, roughness=0.2))
    inp = extension.addon.ops.gather(bpy.context)
    sc, _ = extension.addon.ops.solver_scene(inp)
    d = next(o for o in sc.objects if o.name == "Desk")
    assert d.specular == pytest.approx(RHO, abs=1e-6) and sc.has_optics and inp.scene_solve
    hx = desk.hemilux
    hx.optics_source, hx.specular, hx.spread_deg, hx.transmittance = "CUSTOM", 0.5, 2.0, 0.0
    keys = extension.addon.scene_io.optics_keys_of(desk)
    assert keys == {"specular": pytest.approx(0.5), "spread_deg": pytest.approx(2.0)}
    hx.specular, hx.spread_deg = 0.0, 0.0
    assert extension.addon.scene_io.optics_keys_of(desk) == {}


def test_compute_with_a_mirror_box(extension):
    """Compute Illuminance on the square lamp in an open box whose inside is a mirror (custom
    optics, specular 0.8): the desk's attributes are the solver's scene result for the Scene the
    add-on hands it (same arithmetic: float32 attributes, rtol 1e-6), and the mirror's light is
    in them (the same box black gives clearly less on the desk)."""
    from test_addon_scene import luminaire, copy_faces  # noqa: E402
    luminaire()
    box = bpy.data.objects["Reflector"]
    box.hemilux.reflectance = 0.0
    box.hemilux.optics_source, box.hemilux.specular = "CUSTOM", 0.8
    ops, solver = extension.addon.ops, extension.solver
    inp = ops.gather(bpy.context)
    sc, _ = ops.solver_scene(inp)
    assert sc.has_optics
    assert bpy.ops.hemilux.compute() == {"FINISHED"}
    got = copy_faces("Desk", "irradiance_w_m2")
    ref = solver.solve_scene(sc, ops.solve_settings(inp))
    np.testing.assert_allclose(got, ref.receivers[0].e, rtol=1e-6, atol=1e-9)
    box.hemilux.specular = 0.0  # a black box: the stages alone
    assert bpy.ops.hemilux.compute() == {"FINISHED"}
    black = copy_faces("Desk", "irradiance_w_m2")
    # measured: +9.6 % on the desk's sum (the walls' images of the lamp), against an estimated error
    # of 0.54 % RMS: 5 % separates them
    assert got.sum() > 1.05 * black.sum(), (got, black)


def test_export_photometry_through_the_mirrors(extension):
    """Export Photometry with a mirror box: the table is the luminaire optics' (method "optics"),
    the files are written, and the mirrors (0.8) raise the flux out over the same box black (the
    plain photometry path): the box's inside takes more than the 9.6 % the desk gains in
    test_compute_with_a_mirror_box, so 5 % is a safe floor."""
    from test_addon_scene import luminaire  # noqa: E402
    luminaire()
    box = bpy.data.objects["Reflector"]
    box.hemilux.reflectance = 0.0
    box.hemilux.optics_source, box.hemilux.specular = "CUSTOM", 0.8
    s = bpy.context.scene.hemilux
    s.photometry_c_step, s.photometry_gamma_step, s.photometry_resolution = 45.0, 15.0, 16
    ops, solver = extension.addon.ops, extension.solver
    run, files, _ = ops.export_photometry(bpy.context)
    assert run.result.method == "optics" and any(f.endswith(".ies") for f in files)
    mirror_out = run.result.flux_out
    box.hemilux.specular = 0.0
    black, _, _ = ops.export_photometry(bpy.context)
    assert black.result.method != "optics"
    assert mirror_out > 1.05 * black.result.flux_out, (mirror_out, black.result.flux_out)


def test_an_emitters_own_material_reaches_the_solver(extension):
    """A lamp's material beyond Lambert (its Principled BSDF or the override) goes to the solver
    as any other object's: before, the emitter kept only its diffuse share (0 for a full metal)."""
    lamp, _ = square_over_desk(0.2, 0.5)
    lamp.data.materials.append(_principled(extension, "Chrome", metallic=1.0, roughness=0.2))
    ops = extension.addon.ops
    inp = ops.gather(bpy.context)
    sc, _ = ops.solver_scene(inp)
    e = next(o for o in sc.objects if o.name == "Lamp")
    spread = math.degrees(2 * math.atan(0.2 ** 2 / math.sqrt(2)))
    assert e.role == "emitter" and e.specular == pytest.approx(RHO, abs=1e-6)
    assert e.spread_deg == pytest.approx(spread, abs=1e-3) and e.reflectance == pytest.approx(0.0, abs=1e-6)
    assert sc.has_optics and inp.scene_solve
    hx = lamp.hemilux
    hx.optics_source, hx.specular, hx.spread_deg, hx.transmittance_regular = "CUSTOM", 0.0, 0.0, 0.5
    e = next(o for o in ops.solver_scene(ops.gather(bpy.context))[0].objects if o.name == "Lamp")
    assert e.transmittance_regular == pytest.approx(0.5) and e.specular is None
    hx.transmittance_regular = 0.0
    inp = ops.gather(bpy.context)
    assert not ops.solver_scene(inp)[0].has_optics  # nothing beyond Lambert left: the plain paths


def test_export_photometry_with_a_mirror_lamp(extension):
    """Export Photometry of the lamp in the box (diffuse 0.7, specular 0.1: the optics path either
    way), the lamp itself a mirror (override, specular 0.9 on its front): the table is the optics
    solve of the Scene with the lamp's keys (the same numbers as the solver's API on it: the rays
    are low-discrepancy, deterministic), the lamp's mirror raises the flux out over the same lamp
    black (what the walls send back onto its face is reflected instead of absorbed: the same rays,
    so any increase is the mirror's), and the datasheet's UGR table is written (its luminous area
    from the optics)."""
    from test_addon_scene import luminaire  # noqa: E402
    lamp, _, box = luminaire()
    box.hemilux.reflectance = 0.7
    box.hemilux.optics_source, box.hemilux.specular = "CUSTOM", 0.1
    lamp.hemilux.reflectance_source, lamp.hemilux.reflectance = "CUSTOM", 0.0
    lamp.hemilux.flux_unit, lamp.hemilux.flux = "LM", 100.0
    s = bpy.context.scene.hemilux
    s.photometry_c_step, s.photometry_gamma_step, s.photometry_resolution = 45.0, 15.0, 16
    ops, solver = extension.addon.ops, extension.solver
    black, _, _ = ops.export_photometry(bpy.context)
    assert black.result.method == "optics"
    lamp.hemilux.optics_source, lamp.hemilux.specular = "CUSTOM", 0.9
    run, files, warnings = ops.export_photometry(bpy.context)
    assert run.result.method == "optics" and any(f.endswith("_ugr.csv") for f in files), (files, warnings)
    assert not any("datasheet" in w for w in warnings), warnings
    sio = extension.addon.scene_io
    meshes = [sio.solid(ob, bpy.context.evaluated_depsgraph_get(), 1.0, []) for ob in (lamp, box)]
    sc = ops._luminaire_scene(lamp, [box], meshes, {"flux_lm": 100.0})
    assert sc.objects[0].role == "emitter" and sc.objects[0].specular == pytest.approx(0.9)
    ref = solver.api.scene_photometry(scene=sc, settings=solver.SolveSettings(), c_step_deg=45.0,
                                      gamma_step_deg=15.0, resolution=16, tolerance=float(s.tolerance))
    np.testing.assert_allclose(run.result.intensity_cd, ref.result.intensity_cd, rtol=1e-12, atol=0)
    gain = run.light_output_ratio - black.light_output_ratio  # the forward balances' (bare lamp: 100 lm)
    lost = black.result.decisions["absorbed"]["Lamp"] / 100.0
    print(f"\nmirror lamp: LOR {run.light_output_ratio:.4f}, black lamp {black.light_output_ratio:.4f}, "
          f"which absorbs {lost:.4f} of the lamp flux")
    # every radiosity only grows with the lamp's mirror (a non-negative transfer gained a term), so
    # the box absorbs no less: the gain is at most what the black lamp absorbed
    assert 0 < gain <= lost, (gain, lost)
