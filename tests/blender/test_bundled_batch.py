"""The bundled scene's batch run, exactly what `make demo` runs, on the Blender of this environment:
`python tools/blender_cli.py compute blend_scenes/spiral_desk.blend --out DIR` in a fresh process
(it builds the zip from this checkout, installs it in a temporary user folder and computes).

Two independent checks:
* The README's published figures (section "Two commands": min 67.74, mean 122.8, max 155.6 lux,
  U0 0.552, 1152 patches, escape efficiency 0.5983). The README prints 4 significant digits
  (U0 and the escape efficiency: 3 and 4 decimals), so each value must round to the printed one:
  the tolerance is half a unit of the last printed digit. A change of the scene, the solver or the
  Blender side that moves a published number fails here (and the README must be updated).
* When HEMILUX_BATCH_REFERENCE names the output folder of the same run on another Blender version
  (`make test` passes 5.0.1's outputs to the run on 4.2 LTS), the CSV, EXR and PNG must be equal
  byte for byte and the summary equal in everything but the run time. The .blend file, the solver
  code and numpy are the same in both environments, so there is no rounding to allow for: any
  difference comes from the Blender side (geometry, units, roles, modifiers, UVs read differently).

Desk.png is the desk's plan view (issue 24): 1200 px on its long side, printing 190 mm long, and
exactly the picture the solver draws of the CSV's values on the add-on's own patches of the desk
(read here from the .blend, in this process), compared pixel for pixel through an independent PNG
reader (tests/png_reader.py). The CSV prints E with 15 significant digits: a pixel would differ only
where a value sits within ~1e-13 of a colour step or an isolux level.

HEMILUX_BATCH_OUT: write the outputs there (kept after the tests) instead of a temporary folder.
"""
import json
import os
import subprocess
import sys
from importlib import import_module
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/: the PNG reader
from png_reader import read_png  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "blend_scenes" / "spiral_desk.blend"
FILES = ("Desk.csv", "Desk.exr", "Desk.png")
# (value in the README, half a unit of its last printed digit)
README = {"min": (67.74, 0.005), "mean": (122.8, 0.05), "max": (155.6, 0.05), "u0": (0.552, 0.0005)}
README_ESCAPE = (0.5983, 0.00005)


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    """(stdout, output folder, summary) of one batch run in a fresh process."""
    out = Path(os.environ.get("HEMILUX_BATCH_OUT") or tmp_path_factory.mktemp("batch")).resolve()
    # the subprocess makes its own temporary Blender user folder, as `make demo` does
    env = {k: v for k, v in os.environ.items() if k != "BLENDER_USER_RESOURCES"}
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "blender_cli.py"), "compute", str(SCENE),
                           "--out", str(out)], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = json.loads((out / "hemilux_summary.json").read_text())
    return proc.stdout, out, summary


def test_the_readme_figures(batch):
    stdout, out, summary = batch
    assert sorted(os.listdir(out)) == sorted([*FILES, "hemilux_summary.json"])
    (desk,) = summary["receivers"]
    assert (desk["name"], desk["patches"], summary["unit"]) == ("Desk", 1152, "lux")
    assert (summary["method"], summary["resolution"]) == ("focused", 48)
    for key, (value, tol) in README.items():
        assert abs(desk[key] - value) <= tol, (key, desk[key], value)
    assert abs(summary["escape_fraction"] - README_ESCAPE[0]) <= README_ESCAPE[1]
    # the printed table is the one the README shows
    row = next(line for line in stdout.splitlines() if line.startswith("Desk "))
    assert row.split() == ["Desk", "1152", "67.74", "122.8", "155.6", "0.552"]


def test_equal_to_the_other_blender_version(batch):
    ref = os.environ.get("HEMILUX_BATCH_REFERENCE")
    if not ref:
        pytest.skip("HEMILUX_BATCH_REFERENCE not set (make test sets it for the run on Blender 4.2)")
    ref = Path(ref)
    assert (ref / "hemilux_summary.json").is_file(), f"no batch outputs from the other version in {ref}"
    _, out, summary = batch
    assert out.resolve() != ref.resolve()
    for name in FILES:
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name
    other = json.loads((ref / "hemilux_summary.json").read_text())
    summary, other = dict(summary), dict(other)
    summary.pop("seconds"), other.pop("seconds")
    assert summary == other


def test_the_desk_picture_is_the_plan_view_of_its_csv(batch, extension):
    _, out, _ = batch
    png = read_png(out / "Desk.png")
    assert max(png["rgb"].shape[:2]) == 1200 and png["text"]["Title"] == "Desk: illuminance"
    assert png["dpi"] == pytest.approx(1200 * 25.4 / 190, rel=1e-3)
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    scene_io = extension.addon.scene_io
    desk = bpy.data.objects["Desk"]
    rec = scene_io.receiver_input(desk, bpy.context.evaluated_depsgraph_get(), scene_io.metres_per_unit(bpy.context.scene))
    rows = np.loadtxt(out / "Desk.csv", delimiter=",", skiprows=1, ndmin=2)
    np.testing.assert_allclose(rows[:, :3], rec.patches.centroids, atol=1e-9)  # row i is patch i
    pictures = import_module(extension.__name__ + ".solver.report.pictures")
    (want,) = pictures.receiver_pictures("Desk", rec.patches.corners, rows[:, 6], unit="lux")
    assert np.array_equal(png["rgb"], want.picture.rgb)
    x0, y0, x1, y1 = want.picture.map_box
    assert abs((x1 - x0) * 0.6 - (y1 - y0)) <= 2  # the desk is 1.0 m x 0.6 m
    assert want.picture.view.name == "plan" and len(want.picture.levels) >= 3
