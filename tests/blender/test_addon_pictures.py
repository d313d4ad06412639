"""The pictures the add-on writes next to the .blend (issue 24): a plan view per receiver (one per
facing direction for a ring of walls), a value chart per grid, the UV lightmap preview only for a
curved receiver, which has no plan view.

References: the receivers' own dimensions (a 2 m x 1 m desk draws a map twice as wide as high;
a ring of four walls gets four pictures named after the way each faces), and the solver's
picture functions called here on the outcome's float64 values (the add-on must write exactly that
picture: same values in patch order, corners, unit, size, colours; compared pixel for pixel
through an independent PNG reader, tests/png_reader.py).
"""
import os
import sys
from importlib import import_module
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/: the PNG reader
from addon_scenes import plane, square_over_desk  # noqa: E402
from png_reader import read_png  # noqa: E402

SIZE = 600  # the pictures' long side here (the default 1200 takes four times as long to draw)


def pictures(extension):
    return import_module(extension.__name__ + ".solver.report.pictures")


def outputs(s):
    return sorted(os.listdir(s.output_folder))


def test_plan_view_of_a_desk_is_the_solvers_picture(extension):
    lamp, desk = square_over_desk(0.2, 0.5, desk=1.0, patch=0.1)
    desk.scale = (2.0, 1.0, 1.0)  # a 2 m x 1 m desk (its UVs still cover the unit square)
    s = bpy.context.scene.hemilux
    s.picture_size = SIZE
    inp, out = extension.addon.ops.compute(bpy.context)
    assert outputs(s) == ["Desk.csv", "Desk.exr", "Desk.png", "hemilux_summary.json"]
    png = read_png(os.path.join(s.output_folder, "Desk.png"))
    (want,) = pictures(extension).receiver_pictures("Desk", inp.receivers[0].patches.corners, out.receivers[0].values,
                                                    unit="W/m2", long_side_px=SIZE)
    assert want.suffix == "" and np.array_equal(png["rgb"], want.picture.rgb)
    assert max(png["rgb"].shape[:2]) == SIZE and png["text"]["Title"] == "Desk: irradiance"
    x0, y0, x1, y1 = want.picture.map_box
    assert abs((x1 - x0) - 2 * (y1 - y0)) <= 2, "2:1 like the desk, not the square UV map"
    assert len(want.picture.levels) >= 2  # labelled isolux lines
    assert png["dpi"] == pytest.approx(SIZE * 25.4 / 190, rel=1e-3)  # the long side prints 190 mm


def test_a_fixed_scale_is_the_pictures_scale(extension):
    lamp, desk = square_over_desk(0.2, 0.5, desk=1.0, patch=0.25)
    s = bpy.context.scene.hemilux
    s.picture_size, s.scale_mode, s.scale_min, s.scale_max, s.colour_map = SIZE, "FIXED", 0.0, 0.05, "VIRIDIS"
    inp, out = extension.addon.ops.compute(bpy.context)
    png = read_png(os.path.join(s.output_folder, "Desk.png"))
    (want,) = pictures(extension).receiver_pictures("Desk", inp.receivers[0].patches.corners, out.receivers[0].values,
                                                    unit="W/m2", long_side_px=SIZE, scale=tuple(out.scale),
                                                    colour_map="VIRIDIS")
    assert out.scale == pytest.approx((0.0, 0.05))  # the panel's (float32) values
    assert want.picture.scale == tuple(out.scale) and np.array_equal(png["rgb"], want.picture.rgb)
    auto = pictures(extension).receiver_pictures("Desk", inp.receivers[0].patches.corners, out.receivers[0].values,
                                                 unit="W/m2", long_side_px=SIZE, colour_map="VIRIDIS")[0]
    assert not np.array_equal(png["rgb"], auto.picture.rgb)  # the scale made a difference


def ring_of_walls(size=2.0):
    """Four walls of a size x size x size room around the origin, in one object, normals inward."""
    h = size / 2
    verts = [(x, y, z) for z in (-h, h) for x, y in ((-h, -h), (h, -h), (h, h), (-h, h))]
    faces = [(k, k + 4, (k + 1) % 4 + 4, (k + 1) % 4) for k in range(4)]  # wound to face the inside
    mesh = bpy.data.meshes.new("Walls")
    mesh.from_pydata(verts, [], faces)
    mesh.uv_layers.new(name="UVMap")
    walls = bpy.data.objects.new("Walls", mesh)
    bpy.context.scene.collection.objects.link(walls)
    assert all(np.dot(p.normal, p.center) < 0 for p in mesh.polygons), "inward"
    return walls


def test_a_ring_of_walls_gets_one_picture_per_wall(extension):
    lamp, desk = square_over_desk(0.2, 0.5, desk=1.0, patch=0.5)
    desk.hemilux.role = "NONE"
    walls = ring_of_walls()
    walls.hemilux.role, walls.hemilux.patch_size = "RECEIVER", 0.5
    s = bpy.context.scene.hemilux
    s.picture_size = SIZE
    inp, out = extension.addon.ops.compute(bpy.context)
    names = [f"Walls-facing{d}.png" for d in ("+x", "-x", "+y", "-y")]
    assert outputs(s) == sorted(["Walls.csv", "Walls.exr", *names, "hemilux_summary.json"])
    drawn = pictures(extension).receiver_pictures("Walls", inp.receivers[0].patches.corners, out.receivers[0].values,
                                                  unit="W/m2", long_side_px=SIZE)
    assert sorted(f"Walls{d.suffix}.png" for d in drawn) == sorted(names)
    for d in drawn:
        png = read_png(os.path.join(s.output_folder, f"Walls{d.suffix}.png"))
        assert np.array_equal(png["rgb"], d.picture.rgb)
        x0, y0, x1, y1 = d.picture.map_box
        assert abs((x1 - x0) - (y1 - y0)) <= 2  # each wall is 2 m x 2 m
        assert d.picture.view.name == "surface" and abs(d.picture.view.v[2]) == pytest.approx(1.0)  # height up
    item = s.results.receivers[0]
    assert sorted(os.path.basename(f) for f in item.files.split(";") if f.endswith(".png")) == sorted(names)


def test_a_curved_receiver_keeps_its_uv_lightmap_preview(extension):
    lamp, desk = square_over_desk(0.2, 0.5, desk=1.0, patch=0.5)
    desk.hemilux.role = "NONE"
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.3, location=(0, 0, -0.2), segments=16, ring_count=8)
    ball = bpy.context.active_object
    ball.name = "Ball"
    ball.hemilux.role, ball.hemilux.patch_size = "RECEIVER", 0.0
    s = bpy.context.scene.hemilux
    s.picture_size = SIZE
    inp, out = extension.addon.ops.compute(bpy.context)
    assert outputs(s) == ["Ball.csv", "Ball.exr", "Ball.png", "hemilux_summary.json"]
    assert not pictures(extension).receiver_plan("Ball", inp.receivers[0].patches.corners).parts
    ro = out.receivers[0]
    want = extension.addon.colour.preview_image(np.where(ro.covered, ro.lightmap, np.nan), *out.scale, "LINEAR",
                                                "RAINBOW", "W/m2")
    assert np.array_equal(read_png(os.path.join(s.output_folder, "Ball.png"))["rgb"], want)
    assert any("no plan view" in w for w in inp.warnings)


def test_a_grid_gets_a_value_chart(extension):
    lamp, desk = square_over_desk(0.2, 0.5, desk=1.0, patch=0.25)
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=4, y_subdivisions=4, size=0.6, location=(0, 0, 0.1))
    grid = bpy.context.active_object
    grid.name = "Points"
    grid.hemilux.role = "GRID"
    s = bpy.context.scene.hemilux
    s.picture_size = SIZE
    inp, out = extension.addon.ops.compute(bpy.context)
    assert outputs(s) == ["Desk.csv", "Desk.exr", "Desk.png", "Points.csv", "Points.png", "hemilux_summary.json"]
    g, go = inp.grids[0], out.grids[0]
    want = pictures(extension).grid_picture("Points", g.points, go.values, normals=g.normals, unit="W/m2",
                                            long_side_px=SIZE)
    assert want.kind == "chart" and np.array_equal(read_png(os.path.join(s.output_folder, "Points.png"))["rgb"],
                                                   want.rgb)
    # the 16 values printed where the points lie, each the chart's text of the computed value
    texts = pictures(extension).planview.chart_texts(go.values)
    assert sorted(lb.text for lb in want.labels if lb.kind == "value") == sorted(texts)


def test_plane_receiver_rotated_upright_is_seen_in_its_own_plane(extension):
    """A wall (a plane turned upright) is drawn in its own plane, height up, with its own size."""
    lamp, desk = square_over_desk(0.2, 0.5, desk=1.0, patch=0.25)
    desk.hemilux.role = "NONE"
    wall = plane("Wall", 1.0, (0, 0.6, 0.5), (np.pi / 2, 0, 0))
    wall.scale = (1.5, 1.0, 1.0)  # 1.5 m wide, 1 m high
    wall.hemilux.role, wall.hemilux.patch_size = "RECEIVER", 0.25
    s = bpy.context.scene.hemilux
    s.picture_size = SIZE
    inp, out = extension.addon.ops.compute(bpy.context)
    (want,) = pictures(extension).receiver_pictures("Wall", inp.receivers[0].patches.corners, out.receivers[0].values,
                                                    unit="W/m2", long_side_px=SIZE)
    assert np.array_equal(read_png(os.path.join(s.output_folder, "Wall.png"))["rgb"], want.picture.rgb)
    x0, y0, x1, y1 = want.picture.map_box
    assert want.picture.view.name == "surface" and abs((x1 - x0) - 1.5 * (y1 - y0)) <= 2
