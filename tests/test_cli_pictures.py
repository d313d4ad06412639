"""The pictures of `scene --out` and `irradiance --png` (issue 24), run as a user would (subprocess).

References:
* the geometry, by construction: a 3 x 3 x 2.5 m box room gets six pictures named after the way
  each face looks (its floor and ceiling in plan, square; its walls upright, 3:2.5), a flat desk
  one picture with the desk's own aspect ratio, a ring of walls four;
* the values: each picture must be exactly the one the solver's picture functions draw from the
  command's own CSV (E in row order, the rows being make_patches' patches: their centroids are
  checked against the CSV's x, y, z first), compared pixel for pixel through an independent PNG
  reader (tests/png_reader.py, PIL as well where installed). The CSV prints E with 15 significant
  digits, ~1e-15 from the values drawn: a pixel would differ only if a value sat within ~1e-13 of
  a colour step or an isolux level, so the comparison is exact;
* the print size: the stored resolution prints the long side 190 mm long.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from png_reader import read_png
from solver import api, mesh_from_arrays
from solver.core.lamps import box, desk
from solver.core.mesh import make_patches
from solver.formats import planview
from solver.formats.meshio import read_mesh, write_obj
from solver.report import pictures

ROOT = Path(__file__).absolute().parent.parent
SIZE = 400  # the long side here (the default 1200 draws nine times as many pixels)


def run(*args):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "solver", *map(str, args)], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=600)


def read_csv(path):
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def refused(proc, folder, before, fragment):
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stderr.startswith("error: ") and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert fragment in proc.stderr, proc.stderr
    assert sorted(os.listdir(folder)) == before, "nothing written"


# --- the scene command -----------------------------------------------------------------------

@pytest.fixture(scope="module")
def room(tmp_path_factory):
    d = tmp_path_factory.mktemp("room")
    write_obj(d / "room.obj", box((0, 0, 0), (3, 3, 2.5), True, "room"))
    write_obj(d / "lamp.obj", box((1.4, 1.4, 2.2), (1.6, 1.6, 2.3), False, "lamp"))
    (d / "grid.csv").write_text("x,y,z,nx,ny,nz\n" + "".join(f"{x},{y},0.85,0,0,1\n" for x in (0.5, 1.5, 2.5)
                                                            for y in (0.5, 1.5, 2.5)))
    (d / "s.toml").write_text('unit = "m"\n[solve]\nmethod = "hemicube"\nresolution = 32\nlamp_samples = 12\n'
                              '[[object]]\nname = "Lamp"\nmesh = "lamp.obj"\nrole = "emitter"\nflux_lm = 1000\n'
                              '[[object]]\nname = "Room"\nmesh = "room.obj"\nrole = "receiver"\nreflectance = 0.5\n'
                              'patch_size = 0.8\n[[grid]]\nname = "Work"\npoints = "grid.csv"\n')
    out = d / "out"
    p = run("scene", d / "s.toml", "--out", out, "--workers", "1", "--quiet", "--png-size", SIZE)
    assert p.returncode == 0, p.stderr
    return d, out


FACES = ("+x", "-x", "+y", "-y", "+z", "-z")


@pytest.mark.slow
def test_scene_draws_a_picture_per_facing_direction_and_a_chart(room):
    d, out = room
    names = [f"Room-facing{f}.png" for f in FACES]
    assert sorted(os.listdir(out)) == sorted(["Room.csv", "Work.csv", "Work.png", "summary.json", *names])
    rows = read_csv(out / "Room.csv")
    sf = api.read_scene(d / "s.toml")
    patches = make_patches(sf.scene.objects[1].mesh, 0.8)
    np.testing.assert_allclose(rows[:, :3], patches.centroids, atol=1e-9)  # row i is patch i
    drawn = {x.suffix: x.picture for x in pictures.receiver_pictures("Room", patches.corners, rows[:, 6], unit="lux",
                                                                    long_side_px=SIZE)}
    assert sorted(drawn) == sorted(f"-facing{f}" for f in FACES)
    masks = {part.suffix: part.mask for part in pictures.receiver_plan("Room", patches.corners).parts}
    for suffix, pic in drawn.items():
        png = read_png(out / f"Room{suffix}.png")
        assert np.array_equal(png["rgb"], pic.rgb), suffix
        assert max(png["rgb"].shape[:2]) == SIZE and png["dpi"] == pytest.approx(SIZE * 25.4 / 190, rel=1e-3)
        assert png["text"]["Title"] == f"Room (facing {suffix[7:]}): illuminance"
        # each face on its own colour scale: its own patches' range (the ceiling's hot spot over
        # the lamp would leave the walls one colour on the room's range)
        assert pic.scale == planview.auto_scale(rows[masks[suffix], 6]), suffix
        x0, y0, x1, y1 = pic.map_box
        ratio = 1.0 if suffix[-1] == "z" else 3.0 / 2.5
        assert abs((x1 - x0) - ratio * (y1 - y0)) <= 2, (suffix, pic.map_box)
        assert pic.view.name == ("plan" if suffix[-1] == "z" else "surface")
        if suffix[-1] != "z":  # a wall: height up, seen from inside the room (the side it faces)
            assert pic.view.v[2] == pytest.approx(1.0) and pic.view.w @ np.array(
                [1.0 if suffix[-2:] == "+x" else -1.0 if suffix[-2:] == "-x" else 0.0,
                 1.0 if suffix[-2:] == "+y" else -1.0 if suffix[-2:] == "-y" else 0.0, 0.0]) == pytest.approx(1.0)
    # the grid: its nine values printed where its points lie, as the CSV has them
    work = read_csv(out / "Work.csv")
    chart = pictures.grid_picture("Work", work[:, :3], work[:, 6], normals=work[:, 3:6], unit="lux", long_side_px=SIZE)
    assert chart.kind == "chart" and np.array_equal(read_png(out / "Work.png")["rgb"], chart.rgb)
    assert sorted(lb.text for lb in chart.labels if lb.kind == "value") == sorted(planview.chart_texts(work[:, 6]))
    doc = json.loads((out / "summary.json").read_text())
    assert doc["grids"][0]["points"] == 9


@pytest.mark.slow
def test_no_png_and_a_bad_size(room):
    d, _ = room
    out = d / "plain"
    p = run("scene", d / "s.toml", "--out", out, "--workers", "1", "--quiet", "--no-png")
    assert p.returncode == 0, p.stderr
    assert sorted(os.listdir(out)) == ["Room.csv", "Work.csv", "summary.json"]
    before = sorted(os.listdir(d))
    refused(run("scene", d / "s.toml", "--out", d / "bad", "--png-size", "100"), d, before, "--png-size")


# --- the irradiance command ------------------------------------------------------------------

@pytest.fixture(scope="module")
def lamp_and_receivers(tmp_path_factory):
    d = tmp_path_factory.mktemp("irr")
    h = 0.1  # a 0.2 m square lamp 0.5 m above the origin, facing down
    write_obj(d / "lamp.obj", mesh_from_arrays([(-h, -h, 0.5), (-h, h, 0.5), (h, h, 0.5), (h, -h, 0.5)],
                                               [(0, 1, 2), (0, 2, 3)], name="lamp")[0])
    write_obj(d / "desk.obj", desk(1.6, 0.8, 0.0, quads=(4, 2)))
    walls = box((-1, -1, -1), (1, 1, 0.4), True, "walls")  # a room's four walls, no floor or ceiling
    corners = walls.corners
    n = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    keep = np.abs(n[:, 2]) < 1e-9
    write_obj(d / "walls.obj", mesh_from_arrays(walls.vertices, walls.triangles[keep], name="walls")[0])
    pts = np.array([(x, y, 0.0) for y in np.linspace(-0.3, 0.3, 4) for x in np.linspace(-0.6, 0.6, 5)])
    (d / "points.csv").write_text("x,y,z,nx,ny,nz\n" + "".join(f"{x},{y},{z},0,0,1\n" for x, y, z in pts))
    return d


def irradiance(d, receivers, *extra):
    return run("irradiance", "--emitter", d / "lamp.obj", "--flux-lm", 100, "--method", "analytic", "--receivers",
               d / receivers, "--workers", 1, "--png-size", SIZE, *extra)


def test_irradiance_plan_view_of_a_desk(lamp_and_receivers):
    d = lamp_and_receivers
    p = irradiance(d, "desk.obj", "--patch-size", 0.1, "--out", d / "desk.csv", "--png", d / "desk.png")
    assert p.returncode == 0, p.stderr
    rows = read_csv(d / "desk.csv")
    patches = make_patches(read_mesh(d / "desk.obj"), 0.1)
    np.testing.assert_allclose(rows[:, :3], patches.centroids, atol=1e-9)
    (want,) = pictures.receiver_pictures("desk", patches.corners, rows[:, 6], unit="lux", long_side_px=SIZE)
    png = read_png(d / "desk.png")
    assert want.suffix == "" and np.array_equal(png["rgb"], want.picture.rgb)
    x0, y0, x1, y1 = want.picture.map_box
    assert max(png["rgb"].shape[:2]) == SIZE and abs((x1 - x0) - 2 * (y1 - y0)) <= 2  # 1.6 m x 0.8 m
    assert want.picture.view.name == "plan" and len(want.picture.levels) >= 2


def test_irradiance_value_chart_of_points(lamp_and_receivers):
    d = lamp_and_receivers
    p = irradiance(d, "points.csv", "--out", d / "points_E.csv", "--png", d / "points.png")
    assert p.returncode == 0, p.stderr
    rows = read_csv(d / "points_E.csv")
    want = pictures.grid_picture("points", rows[:, :3], rows[:, 6], normals=rows[:, 3:6], unit="lux",
                                 long_side_px=SIZE)
    assert want.kind == "chart" and np.array_equal(read_png(d / "points.png")["rgb"], want.rgb)
    assert sorted(lb.text for lb in want.labels if lb.kind == "value") == sorted(planview.chart_texts(rows[:, 6]))


def test_irradiance_ring_of_walls_gets_four_pictures(lamp_and_receivers):
    d = lamp_and_receivers
    out = d / "walls"
    p = irradiance(d, "walls.obj", "--patch-size", 0.5, "--out", out / "w.csv", "--png", out / "w.png")
    assert p.returncode == 0, p.stderr
    assert sorted(os.listdir(out)) == sorted(["w.csv"] + [f"w-facing{f}.png" for f in FACES[:4]])


def test_irradiance_png_refused(lamp_and_receivers):
    d = lamp_and_receivers
    before = sorted(os.listdir(d))
    refused(irradiance(d, "desk.obj", "--out", d / "x.csv", "--png", d / "x.jpg"), d, before, "must end in .png")
    refused(irradiance(d, "desk.obj", "--out", d / "x.csv", "--png", d / "x.png", "--png-size", "20000"), d, before,
            "--png-size")
    refused(irradiance(d, "desk.obj", "--out", d / "x.csv", "--json", d / "x.png", "--png", d / "x.png"), d, before,
            "same file")
