"""The batch command: the handler behind `blender -c hemilux`, tools/blender_cli.py, the bundled scenes."""
import json
import os
import subprocess
import sys
from importlib import import_module

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon_scenes import f_rectangle, square_over_desk  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def csv_rows(path):
    with open(path) as f:
        assert f.readline().strip() == "x,y,z,nx,ny,nz,E"
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


@pytest.fixture
def blend(extension, tmp_path):
    """The square lamp over a desk with no roles set, saved."""
    lamp, desk = square_over_desk(0.2, 0.5, desk=1.0, patch=0.3)
    lamp.hemilux.role = desk.hemilux.role = "NONE"
    bpy.context.scene.hemilux.method = "hemicube"
    path = str(tmp_path / "square.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    return path


@pytest.fixture
def cli(extension):
    return import_module(extension.__name__ + ".addon.cli")


ARGS = ["--emitter", "Lamp", "--flux-w", "0.04", "--receiver", "Desk", "--method", "analytic", "--no-escape"]


def test_compute_with_options(cli, blend, tmp_path):
    out, saved = tmp_path / "out", tmp_path / "lit.blend"
    assert cli.main(["compute", blend, "--out", str(out), "--save", str(saved), *ARGS]) == 0
    assert sorted(os.listdir(out)) == ["Desk.csv", "Desk.exr", "Desk.png", "hemilux_summary.json"]
    rows = csv_rows(out / "Desk.csv")
    np.testing.assert_allclose(rows[:, 6], f_rectangle(rows[:, :3], -0.1, 0.1, -0.1, 0.1, 0.5), rtol=2e-6)
    summary = json.loads((out / "hemilux_summary.json").read_text())
    assert summary["unit"] == "W/m2" and summary["method"] == "analytic"
    assert summary["receivers"][0]["mean"] == pytest.approx(bpy.context.scene.hemilux.results.receivers[0].mean)

    bpy.ops.wm.open_mainfile(filepath=str(saved))
    assert bpy.data.objects["Lamp"].hemilux.role == "EMITTER"
    assert bpy.data.objects["Desk_hemilux"].data.attributes.get("irradiance_w_m2") is not None


def test_roles_from_the_objects(cli, blend, tmp_path):
    bpy.ops.wm.open_mainfile(filepath=blend)
    bpy.data.objects["Lamp"].hemilux.role = "EMITTER"
    bpy.data.objects["Desk"].hemilux.role = "RECEIVER"
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    out = tmp_path / "out"
    assert cli.main(["compute", blend, "--out", str(out), "--method", "analytic", "--no-escape"]) == 0
    assert (out / "Desk.csv").is_file()


@pytest.mark.parametrize("argv, code", [
    (["compute", "{blend}", "--out", "{out}", "--emitter", "Nope"], 1),
    (["compute", "{blend}", "--out", "{out}"], 1),                        # no roles set in the file
    (["compute", "{blend}", "--out", "{out}", "--flux-lm", "1", "--flux-w", "1"], 2),
    (["compute", "{blend}", "--out", "{out}", "--method", "magic"], 2),
    (["compute", "missing.blend", "--out", "{out}"], 1),
    (["compute", "{blend}"], 2),                                          # --out is required
])
def test_errors_give_exit_codes(cli, blend, tmp_path, argv, code):
    argv = [a.format(blend=blend, out=tmp_path / "out") for a in argv]
    assert cli.main(argv) == code


def test_tools_blender_cli_runs_the_same_command(cli, blend, tmp_path):
    """python tools/blender_cli.py: a fresh process with only the bpy module."""
    a, b = tmp_path / "a", tmp_path / "b"
    assert cli.main(["compute", blend, "--out", str(a), *ARGS]) == 0
    env = {k: v for k, v in os.environ.items() if k != "BLENDER_USER_RESOURCES"}
    proc = subprocess.run([sys.executable, os.path.join(ROOT, "tools", "blender_cli.py"), "compute", blend,
                           "--out", str(b), *ARGS], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Desk" in proc.stdout and "U0" in proc.stdout
    assert (a / "Desk.csv").read_text() == (b / "Desk.csv").read_text()


@pytest.mark.parametrize("name, receivers", [
    ("spiral_desk.blend", {"Desk"}),
    ("stick_room.blend", {"Floor", "Ceiling", "Wall North", "Wall South", "Wall East", "Wall West"}),
])
def test_bundled_scenes_have_their_roles(extension, name, receivers):
    path = os.path.join(ROOT, "blend_scenes", name)
    assert os.path.getsize(path) < 2e6
    bpy.ops.wm.open_mainfile(filepath=path)
    assert tuple(bpy.data.version[:2]) == (4, 2), "saved by Blender 4.2, so every supported version opens it"
    ops = import_module(extension.__name__ + ".addon.ops")
    emitters, recs, occluders = ops.role_objects(bpy.context.scene)
    assert len(emitters) == 1 and emitters[0].hemilux.flux > 0 and len(occluders) == 1
    assert {o.name for o in recs} == receivers
    job = ops.Job(bpy.context)  # everything reads and checks; the solve itself is left to the demo
    assert sum(len(r.patches) for r in job.inputs.receivers) > 500
    job.cancel()


def test_several_emitters_with_their_fluxes_and_the_scene_options(cli, extension, tmp_path):
    """--emitter NAME=FLUX twice (the second lamp at twice the flux), --interreflections,
    --tolerance: E = F1 + 2 F2 in W/m2 (exitances 1 and 2 W/m2, Modest #10, rtol 1e-5 for the
    scene solve's point offset; interreflections on but every reflectance is that of a black
    material, so the indirect part is exactly 0)."""
    from addon_scenes import plane
    lamp, desk = square_over_desk(0.2, 0.5, desk=1.0, patch=0.3)
    lamp.location.x = -0.3
    plane("Lamp2", 0.2, (0.3, 0, 0.5), (np.pi, 0, 0))
    black = extension.addon.compat.new_material("Black", (0.0, 0.0, 0.0))
    for ob in bpy.data.objects:
        ob.hemilux.role = "NONE"
        ob.data.materials.append(black)
    path = str(tmp_path / "two.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    out = tmp_path / "out"
    assert cli.main(["compute", path, "--out", str(out), "--emitter", "Lamp=0.04", "--emitter", "Lamp2=0.08",
                     "--flux-unit", "W", "--receiver", "Desk", "--method", "analytic",
                     "--interreflections", "--tolerance", "0.01"]) == 0
    s = bpy.context.scene.hemilux
    assert s.interreflections and s.tolerance == pytest.approx(0.01)
    with open(out / "Desk.csv") as f:
        assert f.readline().strip() == "x,y,z,nx,ny,nz,E,E_direct,E_indirect"
    rows = np.loadtxt(out / "Desk.csv", delimiter=",", skiprows=1)
    p = rows[:, :3]
    want = f_rectangle(p, -0.4, -0.2, -0.1, 0.1, 0.5) + 2 * f_rectangle(p, 0.2, 0.4, -0.1, 0.1, 0.5)
    np.testing.assert_allclose(rows[:, 6], want, rtol=1e-5)
    np.testing.assert_array_equal(rows[:, 8], 0.0)
    summary = json.loads((out / "hemilux_summary.json").read_text())
    assert summary["energy_balance"]["emitted_flux"] == pytest.approx(0.12, rel=1e-6)
    assert [e["name"] for e in summary["emitters"]] == ["Lamp", "Lamp2"]
    assert cli.main(["compute", path, "--out", str(out), "--emitter", "Lamp=x"]) == 1
