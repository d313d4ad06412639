"""Smoke tests of the scene radiosity benchmark's plumbing (bench/radiosity.py, office_radiance.py).

    .venv/bin/python -m pytest bench/test_radiosity_smoke.py -q      (about 5 s)

1. The modified office copy is a valid scene file whose patch sizes and [solve] keys are the asked
   ones (read back by the solver's own reader), every other key kept.
2. Radiance's calibration end to end: a 1 m x 1 m emitter of 900 lm facing down 1 m above a point
   (Modest's view factor #10, bench/peers.SQUARE_F = 0.2394564705) must give E = (900 lm / 1 m2)
   x F = 215.51 lux through `rtrace -I -ab 0` with the lamp's radiance M / (179 pi) in Radiance
   watts. Tolerance 1 %: Radiance samples a triangle source on a square of its area (peers.py); the
   square is cut into 2 x 16 x 16 triangles, whose bias falls as 1/n^2 (+0.2 % at n = 8 there).
   A missing pi (radiance = exitance) fails by a factor 3.14 (checked); the efficacy 179 lm/W
   cancels (lm -> Radiance watts on the way in, back to lux on the way out), as it must.
"""
from __future__ import annotations

import shutil
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

import radiosity as bench  # noqa: E402


def test_office_copy_is_a_valid_scene(tmp_path):
    from solver.formats.scenefile import read_scene_file
    text = bench.scene_copy(0.5, 0.3, 32, "hemicube", 48, 1e-4)
    f = tmp_path / "office.toml"
    f.write_text(text)
    doc = tomllib.loads(text)
    assert doc["solve"]["tolerance"] == 1e-4 and doc["solve"]["exchange_resolution"] == 32
    scene, settings, _ = read_scene_file(f)
    sizes = {o.name: o.patch_size_m for o in scene.objects}
    assert sizes["Desk"] == 0.3 and sizes["Floor"] == 0.5 and sizes["Walls"] == 0.5
    assert sizes["Lamp1"] in (None, 0)
    assert settings.tolerance == 1e-4 and settings.method == "hemicube"
    orig = tomllib.loads(bench.OFFICE.read_text())
    assert [o["name"] for o in orig["object"]] == [o["name"] for o in doc["object"]]


def _square_scene(tmp_path, n=16):
    u = np.linspace(-0.5, 0.5, n + 1)
    xx, yy = np.meshgrid(u, u)
    v = np.column_stack([xx.ravel(), yy.ravel(), np.ones(xx.size)])
    tri = []
    for i in range(n):
        for j in range(n):
            a, b, c, d = i * (n + 1) + j, i * (n + 1) + j + 1, (i + 1) * (n + 1) + j + 1, (i + 1) * (n + 1) + j
            tri += [(a, c, b), (a, d, c)]  # clockwise seen from above: the normal points down
    lines = [f"v {x} {y} {z}" for x, y, z in v] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in tri]
    (tmp_path / "square.obj").write_text("\n".join(lines) + "\n")
    (tmp_path / "grid.csv").write_text("x,y,z,nx,ny,nz\n0,0,0,0,0,1\n")
    (tmp_path / "s.toml").write_text('unit = "m"\n[[object]]\nname = "Sq"\nmesh = "square.obj"\n'
                                     'role = "emitter"\nflux_lm = 900\n[[grid]]\nname = "G"\npoints = "grid.csv"\n')
    return tmp_path / "s.toml"


@pytest.mark.skipif(shutil.which("rtrace") is None and not __import__("importlib").util.find_spec("pyradiance"),
                    reason="pyradiance (Radiance binaries) not installed")
def test_radiance_calibration_on_a_square(tmp_path):
    import office_radiance
    from peers import SQUARE_F
    toml = _square_scene(tmp_path)
    objs, _, _ = office_radiance.read_scene(toml)
    normal = np.cross(objs[0][2][0, 1] - objs[0][2][0, 0], objs[0][2][0, 2] - objs[0][2][0, 0])
    assert normal[2] < 0  # faces the point
    e, _, _ = office_radiance.radiance_scene_grid(toml, ["-ab", "0", "-ds", "0.2", "-dj", "0", "-dt", "0",
                                                         "-dc", "1"], lamp="light", nproc=1)
    assert e[0] == pytest.approx(900.0 * SQUARE_F, rel=0.01)


def test_timing_only_plumbing(tmp_path, monkeypatch):
    """--timing-only end to end with the solver and Radiance replaced by the cached reference:
    every part runs, errors are 0 against the reference itself, the JSON gets its three keys."""
    fine = bench.read_json(bench.CACHE)["fine"]

    def fake_run(room, desk, exchange, method="auto", resolution=0, tolerance=1e-3, workers=2, indirect=True):
        return dict(fine, settings=dict(room=room, desk=desk, exchange=exchange, method=method,
                                        resolution=resolution, tolerance=tolerance), shooting=int(1000 / room))

    def fake_radiance(params, nproc=2):
        e = fine["e_direct"] if " -ab 0 " in f" {params} " else fine["e"]
        return dict(params=params, e=e, seconds=1.0, load_before=0.0, load_after=0.0, grid_mean=float(np.mean(e)))

    monkeypatch.setattr(bench, "run", fake_run)
    monkeypatch.setattr(bench, "radiance_run", fake_radiance)
    monkeypatch.setattr(bench, "patch_size_for", lambda n: 1000.0 / n)
    out = tmp_path / "bench.json"
    bench.main(["--timing-only", "--json", str(out), "--sizes", "1000,4000"])
    doc = bench.read_json(out)
    assert set(doc) == {"accuracy_quiet", "radiance_quiet", "scaling_quiet"}
    assert all(r["rms"] == 0 for r in doc["accuracy_quiet"] + doc["radiance_quiet"])
    assert doc["scaling_quiet"][1]["growth_per_doubling"]["time"] == 1.0
