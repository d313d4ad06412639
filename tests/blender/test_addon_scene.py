"""Scenes in the add-on (issue 9 item 7, issue 11 item 1): several emitters, grids, reflectances
from materials, interreflections, the energy balance, the tolerance; cancel during the solve.

References and tolerances:
* closed form: the form factor of a square lamp (Modest #10, addon_scenes.f_rectangle). A scene
  solve offsets result points by 1e-6 scene radii along their normal (radiosity.OFFSET_REL), which
  changes F by ~1e-6 relative at c = 0.5 m; attributes are float32 (6e-8): rtol 1e-5.
* the solver's own scene result for a Scene built here from the mesh arrays read independently
  of addon/scene_io.py (vertices, loop triangles, world matrix): the same arithmetic, so only the
  float32 attribute rounding separates them: rtol 1e-6 (atol 1e-9 for zeros).
"""
import os

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon_scenes import attribute, f_rectangle, plane, snapshot, square_over_desk  # noqa: E402

A, C = 0.2, 0.5
ATTR = "irradiance_w_m2"
DIRECT, INDIRECT = "irradiance_direct_w_m2", "irradiance_indirect_w_m2"


def two_lamps():
    """Two one-sided square lamps (exitance 1 W/m2) 0.3 m either side of the desk's centre."""
    lamp, desk = square_over_desk(A, C, desk=1.0, patch=0.3)
    lamp.location.x = -0.3
    lamp2 = plane("Lamp2", A, (0.3, 0, C), (np.pi, 0, 0))
    lamp2.hemilux.role, lamp2.hemilux.flux, lamp2.hemilux.flux_unit = "EMITTER", A * A, "W"
    return lamp, lamp2, desk


def arrays(ob):
    """World vertices and loop triangles of an object's mesh, read here (not by scene_io)."""
    me = ob.data
    co = np.empty(len(me.vertices) * 3)
    me.vertices.foreach_get("co", co)
    me.calc_loop_triangles()
    tri = np.empty(len(me.loop_triangles) * 3, np.int64)
    me.loop_triangles.foreach_get("vertices", tri)
    m = np.array(ob.matrix_world)
    return co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3], tri.reshape(-1, 3)


def copy_faces(name, attr):
    return attribute(bpy.data.objects[name + "_hemilux"].data, attr + "_face")


def test_two_emitters_give_the_sum_of_each_alone(extension):
    lamp, lamp2, desk = two_lamps()
    assert bpy.ops.hemilux.compute() == {"FINISHED"}
    both = copy_faces("Desk", ATTR)
    np.testing.assert_array_equal(copy_faces("Desk", INDIRECT), 0.0)  # interreflections off
    np.testing.assert_array_equal(copy_faces("Desk", DIRECT), both)
    r = bpy.context.scene.hemilux.results
    assert r.scene_solve and r.emitted_flux == pytest.approx(2 * A * A, rel=1e-6)  # FloatProperty: float32

    alone = []
    for off, on in ((lamp2, lamp), (lamp, lamp2)):
        off.hemilux.role, on.hemilux.role = "NONE", "EMITTER"
        assert bpy.ops.hemilux.compute() == {"FINISHED"}
        alone.append(copy_faces("Desk", ATTR))
    np.testing.assert_allclose(both, alone[0] + alone[1], rtol=1e-5)

    pts = np.loadtxt(os.path.join(bpy.context.scene.hemilux.output_folder, "Desk.csv"),
                     delimiter=",", skiprows=1)[:, :3]
    h = A / 2
    exact = (f_rectangle(pts, -0.3 - h, -0.3 + h, -h, h, C) + f_rectangle(pts, 0.3 - h, 0.3 + h, -h, h, C))
    np.testing.assert_allclose(both, exact, rtol=1e-5)


def test_reflectance_from_the_material_and_overridden(extension):
    lamp, desk = square_over_desk(A, C)
    compat, scene_io = extension.addon.compat, extension.addon.scene_io
    rgb = (0.6, 0.3, 0.1)
    desk.data.materials.append(compat.new_material("Paint", rgb))
    expected = 0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]  # BT.709 luminance, linear
    assert scene_io.reflectance_of(desk) == pytest.approx(expected, abs=1e-6)
    assert scene_io.reflectance_of(lamp) == pytest.approx(0.8, abs=1e-6)  # no material: 0.8 grey
    bpy.context.scene.hemilux.interreflections = True
    inp = extension.addon.ops.gather(bpy.context)
    sc, _ = extension.addon.ops.solver_scene(inp)
    assert {o.name: o.reflectance for o in sc.objects}["Desk"] == pytest.approx(expected, abs=1e-6)
    desk.hemilux.reflectance_source, desk.hemilux.reflectance = "CUSTOM", 0.25
    assert scene_io.reflectance_of(desk) == pytest.approx(0.25)


def room_scene(extension):
    """The square lamp over a desk (rho 0.5 from its material) under a ceiling (occluder, custom
    rho 0.7) that only the desk's reflection lights, and a grid between lamp and desk."""
    lamp, desk = square_over_desk(A, C, desk=1.0, patch=0.25)
    desk.data.materials.append(extension.addon.compat.new_material("Grey", (0.5, 0.5, 0.5)))
    ceiling = plane("Ceiling", 1.0, (0, 0, 0.6), (np.pi, 0, 0))
    ceiling.hemilux.role = "OCCLUDER"
    ceiling.hemilux.reflectance_source, ceiling.hemilux.reflectance = "CUSTOM", 0.7
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=3, y_subdivisions=3, size=0.4, location=(0, 0, 0.25))
    grid = bpy.context.active_object
    grid.name = "Grid"
    grid.hemilux.role = "GRID"
    bpy.context.scene.hemilux.interreflections = True
    return lamp, desk, ceiling, grid


def test_attributes_equal_the_solver_scene_result(extension):
    lamp, desk, ceiling, grid = room_scene(extension)
    assert bpy.ops.hemilux.compute() == {"FINISHED"}
    solver = extension.solver

    def solid(ob):
        return solver.mesh_from_arrays(*arrays(ob), name=ob.name)[0]

    v, t = arrays(desk)
    scene = solver.Scene([
        solver.SceneObject("Lamp", solid(lamp), "emitter", flux_w=A * A, reflectance=0.8),
        solver.SceneObject("Desk", solver.Mesh(v, t, None, "Desk"), "receiver", reflectance=0.5,
                           patch_size_m=0.25),
        solver.SceneObject("Ceiling", solid(ceiling), "occluder", reflectance=0.7)],
        [solver.Grid("Grid", arrays(grid)[0], np.tile([0.0, 0.0, 1.0], (len(grid.data.vertices), 1)))])
    s = bpy.context.scene.hemilux
    ref = solver.solve_scene(scene, solver.SolveSettings(method=s.method, indirect=True, accuracy=s.tolerance))
    rec, g = ref.receivers[0], ref.grids[0]
    assert rec.e_indirect.max() > 1e-3 * rec.e.max(), "the ceiling sends light back"
    for attr, want in ((ATTR, rec.e), (DIRECT, rec.e_direct), (INDIRECT, rec.e_indirect)):
        np.testing.assert_allclose(copy_faces("Desk", attr), want, rtol=1e-6, atol=1e-9)
    for attr, want in ((ATTR, g.e), (DIRECT, g.e_direct), (INDIRECT, g.e_indirect)):
        np.testing.assert_allclose(attribute(grid.data, attr), want, rtol=1e-6, atol=1e-9)

    r = s.results
    assert r.emitted_flux == pytest.approx(ref.emitted_flux, rel=1e-6)
    assert r.escaped_flux == pytest.approx(ref.escaped_flux, rel=1e-6)
    assert r.iterations == ref.iterations and r.iterations >= 1
    assert {row.name: row.flux for row in r.absorbed} == pytest.approx(ref.absorbed_flux, rel=1e-6)
    balance = sum(row.flux for row in r.absorbed) + r.escaped_flux + r.residual_flux + r.balance_error
    assert balance == pytest.approx(r.emitted_flux, rel=1e-6)


def test_grid_is_measured_and_never_blocks(extension):
    lamp, desk, ceiling, grid = room_scene(extension)
    s = bpy.context.scene.hemilux
    s.interreflections = False
    ceiling.hemilux.role = "NONE"
    assert bpy.ops.hemilux.compute() == {"FINISHED"}
    with_grid = copy_faces("Desk", ATTR)
    pts = arrays(grid)[0]
    h = A / 2
    np.testing.assert_allclose(attribute(grid.data, ATTR), f_rectangle(pts, -h, h, -h, h, C - 0.25), rtol=1e-5)
    grid.hemilux.role = "NONE"  # now a direct solve, whose points are not offset: rtol 1e-5
    assert bpy.ops.hemilux.compute() == {"FINISHED"}
    without = copy_faces("Desk", ATTR)
    np.testing.assert_allclose(with_grid, without, rtol=1e-5)
    # the grid's faces (0.4 m square, 0.25 m below the lamp) would shadow the desk's centre to ~0
    assert without.max() > 0.03


def luminaire():
    """The square lamp in an open-bottomed box reflector (rho 0.8) over a desk."""
    lamp, desk = square_over_desk(A, C, desk=1.0, patch=0.5)
    bpy.ops.mesh.primitive_cube_add(size=0.3, location=(0, 0, C + 0.05))
    box = bpy.context.active_object
    box.name = "Reflector"
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="DESELECT")
    bpy.ops.object.mode_set(mode="OBJECT")
    bottom = min(box.data.polygons, key=lambda p: p.center.z)
    bottom.select = True
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.delete(type="FACE")
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.mesh.flip_normals()  # the inside reflects
    bpy.ops.object.mode_set(mode="OBJECT")
    box.hemilux.role = "OCCLUDER"
    box.hemilux.reflectance_source, box.hemilux.reflectance = "CUSTOM", 0.8
    bpy.context.scene.hemilux.interreflections = True
    return lamp, desk, box


def test_light_output_ratio_of_a_luminaire(extension):
    luminaire()
    assert bpy.ops.hemilux.compute() == {"FINISHED"}
    r = bpy.context.scene.hemilux.results
    # the desk (1 m, 0.5 m below) takes only part of the light: most of it escapes the scene
    assert r.escaped_flux > 0.01 * r.emitted_flux
    assert 0.0 < r.light_output_ratio < 1.0
    assert r.light_output_ratio == pytest.approx(r.escaped_flux / r.emitted_flux, rel=0.05)
    from test_addon_register import draw_all  # the panels, drawn into a recording layout
    labels = [t for kind, t in draw_all(extension) if kind == "label"]
    assert "Energy balance (W)" in labels and f"Light output ratio: {r.light_output_ratio:.1%}" in labels
    assert any(t.startswith("  absorbed by Reflector: ") for t in labels)
    assert any(t.startswith("Residual: ") and "iteration" in t for t in labels)


def test_cancel_during_the_interreflections_leaves_the_scene_unchanged(extension):
    room_scene(extension)
    before = snapshot()
    job = extension.addon.ops.Job(bpy.context)
    seen = []
    while not job.step(0.0):
        seen.append(job.status)
        if job.status.startswith("Interreflections"):
            break
    else:
        pytest.fail(f"finished without an iteration in the progress: {seen[-5:]}")
    assert "iteration" in job.status and 0.0 < job.progress < 1.0
    job.cancel()
    assert snapshot() == before


def test_tolerance_steers_auto_and_the_estimate_is_shown(extension):
    lamp, desk = square_over_desk(A, C, desk=1.0, patch=0.3)
    s = bpy.context.scene.hemilux
    s.method, s.tolerance = "auto", 0.02
    inp = extension.addon.ops.gather(bpy.context)
    assert inp.tolerance == pytest.approx(0.02)
    assert bpy.ops.hemilux.compute() == {"FINISHED"}
    r = s.results
    solver = extension.solver
    ref = solver.compute_irradiance(solver.mesh_from_arrays(*arrays(lamp))[0],
                                    *(lambda p: (p.centroids, p.normals))(inp.receivers[0].patches),
                                    flux_w=A * A, tolerance=0.02)
    assert r.error_rms == pytest.approx(ref.error_estimate["rms"], rel=1e-6)
    assert r.error_method == ref.error_estimate["method"]
    np.testing.assert_allclose(copy_faces("Desk", ATTR), ref.irradiance, rtol=1e-6)


def test_scene_solve_passes_the_tolerance_and_shows_the_estimate(extension):
    """Two lamps (a scene solve): the panel's tolerance reaches the solver as SolveSettings.accuracy
    (no warning any more), and the panel shows the scene's combined estimate."""
    lamp, lamp2, desk = two_lamps()
    s = bpy.context.scene.hemilux
    s.method, s.tolerance = "focused", 0.02
    inp = extension.addon.ops.gather(bpy.context)
    assert inp.scene_solve and not any("tolerance" in w for w in inp.warnings)
    settings = extension.addon.ops.solve_settings(inp)
    assert settings.accuracy == pytest.approx(0.02)
    assert bpy.ops.hemilux.compute() == {"FINISHED"}
    scene, _ = extension.addon.ops.solver_scene(inp)
    ref = extension.solver.solve_scene(scene, settings)
    r = s.results
    assert ref.error_estimate["rms"] is not None
    assert r.error_rms == pytest.approx(ref.error_estimate["rms"], rel=1e-5)
    assert r.error_method == ref.error_estimate["how"]
    np.testing.assert_allclose(copy_faces("Desk", ATTR), ref.receivers[0].e, rtol=1e-6)
