"""`python -m solver scene SCENE.toml --out DIR`, run as a user would (subprocess)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from solver.formats.meshio import write_obj

from solver.core.lamps import box

ROOT = Path(__file__).absolute().parent.parent
KEYS = {"unit", "emitted_flux", "absorbed_flux", "escaped_flux", "residual_flux", "iterations", "seconds",
        "decisions", "receivers", "grids", "balance_error", "light_output_ratio"}


def run(*args):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "solver", "scene", *map(str, args)], capture_output=True,
                          text=True, env=env, cwd=ROOT, timeout=600)


@pytest.fixture()
def scene(tmp_path):
    write_obj(tmp_path / "room.obj", box((0, 0, 0), (3, 3, 2.5), True, "room"))
    write_obj(tmp_path / "lamp.obj", box((1.4, 1.4, 2.2), (1.6, 1.6, 2.3), False, "lamp"))
    write_obj(tmp_path / "table.obj", box((1.0, 1.0, 0.65), (2.0, 2.0, 0.7), False, "table"))
    (tmp_path / "grid.csv").write_text("x,y,z,nx,ny,nz\n0.5,0.5,0.85,0,0,1\n2.5,1.5,0.85,0,0,1\n")
    text = '''unit = "m"
[solve]
method = "hemicube"
resolution = 64
lamp_samples = 12
[[object]]
name = "Lamp"
mesh = "lamp.obj"
role = "emitter"
flux_lm = 1000
[[object]]
name = "Room"
mesh = "room.obj"
role = "receiver"
reflectance = 0.5
patch_size = 0.8
[[object]]
name = "Table"
mesh = "table.obj"
role = "occluder"
reflectance = 0.3
[[grid]]
name = "Work"
points = "grid.csv"
'''
    (tmp_path / "s.toml").write_text(text)
    return tmp_path


def read_csv(path):
    lines = Path(path).read_text().splitlines()
    return lines[0], np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])


@pytest.mark.slow
def test_scene_command_writes_results_and_summary(scene):
    out = scene / "out"
    p = run(scene / "s.toml", "--out", out, "--workers", "1", "--quiet")
    assert p.returncode == 0, p.stderr
    assert p.stderr == ""
    assert sorted(x.name for x in out.iterdir()) == sorted(  # pictures: tests/test_cli_pictures.py
        ["Room.csv", "Work.csv", "Work.png", "summary.json"] + [f"Room-facing{f}.png" for f in ("+x", "-x", "+y", "-y",
                                                                                               "+z", "-z")])
    doc = json.loads((out / "summary.json").read_text())
    assert KEYS <= set(doc)
    assert doc["unit"] == "lux" and doc["flux_unit"] == "lm"
    assert set(doc["absorbed_flux"]) == {"Lamp", "Room", "Table"}
    total = sum(doc["absorbed_flux"].values()) + doc["escaped_flux"] + doc["residual_flux"] + doc["balance_error"]
    assert total == pytest.approx(doc["emitted_flux"], rel=1e-9) and doc["emitted_flux"] == 1000
    assert doc["residual_flux"] < 1e-3 * 1000
    for kind, name in (("receivers", "Room"), ("grids", "Work")):
        (item,) = doc[kind]
        assert item["name"] == name and {"min", "mean", "max", "u0", "ud"} <= set(item)
        header, arr = read_csv(out / f"{name}.csv")
        assert header == "x,y,z,nx,ny,nz,E,E_direct,E_indirect"
        np.testing.assert_allclose(arr[:, 6], arr[:, 7] + arr[:, 8], rtol=1e-12)
        assert arr[:, 6].min() == pytest.approx(item["min"], rel=1e-9)
        assert (arr[:, 8] > 0).all()  # the walls reflect
    assert "Room" in doc["decisions"]["emitters"]["Lamp"]["cannot_block"]
    assert "balance error" in p.stdout


@pytest.mark.slow
def test_workers_two_equals_one(scene):
    a = run(scene / "s.toml", "--out", scene / "a", "--workers", "1", "--quiet")
    b = run(scene / "s.toml", "--out", scene / "b", "--workers", "2", "--quiet")
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    for name in ("Room.csv", "Work.csv"):
        np.testing.assert_allclose(read_csv(scene / "a" / name)[1], read_csv(scene / "b" / name)[1],
                                   rtol=1e-10)


@pytest.mark.slow
@pytest.mark.parametrize("edit, message", [
    (lambda t: t + "colour = 1\n", "unknown key"),
    (lambda t: t.replace('"room.obj"', '"missing.obj"'), "not found"),
    (lambda t: t.replace("reflectance = 0.5", "reflectance = 1.0"), "reflectance"),
    (lambda t: t.replace('name = "Table"', 'name = "Room"'), "named 'Room'"),
    (lambda t: t.replace('role = "occluder"', 'role = "emitter"\nflux_w = 2'), "mix lm and W"),
    (lambda t: t.replace("resolution = 64", "resolution = 3"), "resolution"),
])
def test_bad_input_one_error_line_exit_2_nothing_written(scene, edit, message):
    bad = scene / "bad.toml"
    bad.write_text(edit((scene / "s.toml").read_text()))
    p = run(bad, "--out", scene / "out", "--quiet")
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], p.stderr
    assert not (scene / "out").exists()


@pytest.mark.slow
def test_grid_point_inside_a_solid(scene):
    (scene / "grid.csv").write_text("x,y,z,nx,ny,nz\n1.5,1.5,0.68,0,0,1\n")
    p = run(scene / "s.toml", "--out", scene / "out")
    assert p.returncode == 2 and "inside the solid 'Table'" in p.stderr
    assert not (scene / "out").exists()


@pytest.mark.slow
def test_tolerance_option_and_accuracy_key(scene):
    """--tolerance is the direct stage's target error: passed to each lamp's auto (its decisions
    carry it), reported in settings.accuracy and error_estimate; the file's [solve] accuracy is the
    same setting, which the option overrides; [solve] tolerance stays the stopping rule."""
    text = (scene / "s.toml").read_text().replace('method = "hemicube"\nresolution = 64\n', "exchange_resolution = 16\n")
    (scene / "auto.toml").write_text(text.replace("[solve]\n", "[solve]\naccuracy = 0.03\n"))
    p = run(scene / "auto.toml", "--out", scene / "a", "--workers", "1", "--quiet")
    assert p.returncode == 0, p.stderr
    doc = json.loads((scene / "a" / "summary.json").read_text())
    assert doc["settings"]["accuracy"] == 0.03 and doc["settings"]["tolerance"] == 0.001
    assert doc["decisions"]["emitters"]["Lamp"]["tolerance"] == 0.03
    est = doc["error_estimate"]
    assert {"rms", "max", "how", "covers", "not_covered", "indirect_share"} <= set(est)
    assert 0 < est["rms"] <= est["max"] and 0 < est["indirect_share"] < 1
    assert "estimated error of the direct light" in p.stdout
    p = run(scene / "auto.toml", "--out", scene / "b", "--workers", "1", "--quiet", "--tolerance", "0.02")
    assert p.returncode == 0, p.stderr
    doc = json.loads((scene / "b" / "summary.json").read_text())
    assert doc["settings"]["accuracy"] == 0.02 and doc["decisions"]["emitters"]["Lamp"]["tolerance"] == 0.02


@pytest.mark.slow
@pytest.mark.parametrize("args, edit, message", [
    (("--tolerance", "0"), None, "--tolerance"),
    (("--tolerance", "1"), None, "--tolerance"),
    (("--tolerance", "abc"), None, "--tolerance"),
    ((), lambda t: t.replace("[solve]\n", "[solve]\naccuracy = 0\n"), "accuracy"),
    ((), lambda t: t.replace("[solve]\n", "[solve]\naccuracy = 1.5\n"), "accuracy"),
    ((), lambda t: t.replace("[solve]\n", "[solve]\naccuracyy = 0.01\n"), "unknown key 'accuracyy'"),
])
def test_bad_tolerance_one_error_line_exit_2_nothing_written(scene, args, edit, message):
    bad = scene / "bad.toml"
    bad.write_text(edit((scene / "s.toml").read_text()) if edit else (scene / "s.toml").read_text())
    p = run(bad, "--out", scene / "out", "--quiet", *args)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], p.stderr
    assert not (scene / "out").exists()
