"""The luminaire optics in the commands users run (issue 21, second stage): `photometry --scene`
on a luminaire with a transmitting cover goes through the optics solve (solves/optics_photometry.py)
and writes IES / LDT / the polar plot / the summary with its light output ratio.

Reference: the lamp in a diffusely transmitting sphere, covered_sphere_efficiency (references/
optics.py, a closed form of the globe's interreflection). Tolerance: the LOR's standard error over
the replicates at 2^16 lamp rays x 4 replicates is below 1e-3 on this case (test_optics.py measures
it: lor_se), 5 x that = 5e-3, plus 6e-4 for the icospheres' faceting (test_optics.py,
test_lamp_in_transmitting_sphere). Leaving the transmitted path out gives LOR 0 (all is absorbed
or reflected back in), far outside.
"""
from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from references import closed_forms as cf
from references import optics as ro
from solver import api
from solver.core.mesh import Mesh
from solver.core.scene import Scene, SceneObject, SolveSettings

ROOT = Path(__file__).resolve().parents[1]


def _sphere(r, level, name):
    v, t = cf.sphere_mesh(np.zeros(3), r, subdivisions=level)
    return Mesh(np.asarray(v, float), np.asarray(t, np.int64), None, name)


def _area(m):
    c = m.corners
    return float(0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1).sum())


def _write_obj(path, mesh):
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in mesh.vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.triangles]
    path.write_text("\n".join(lines) + "\n")


def _covered_scene(tau=0.5, rho=0.45):
    lamp, globe = _sphere(0.02, 2, "Lamp"), _sphere(0.06, 3, "Globe")
    objs = [SceneObject("Lamp", lamp, role="emitter", flux_lm=900.0),
            SceneObject("Globe", globe, role="receiver", reflectance=rho, transmittance=tau)]
    ref = ro.covered_sphere_efficiency(tau, rho, math.sqrt(_area(lamp)), math.sqrt(_area(globe)), 0.0)
    return Scene(objects=objs), ref, (lamp, globe)


@pytest.mark.slow
def test_scene_photometry_goes_through_the_optics():
    scene, ref, _ = _covered_scene()
    run = api.scene_photometry(scene=scene, settings=SolveSettings(),
                               c_step_deg=30.0, gamma_step_deg=15.0, resolution=16)
    assert run.result.method == "optics"
    assert abs(run.light_output_ratio - ref) < 5e-3 + 6e-4, (run.light_output_ratio, ref)
    # the table's integral is the flux out a second way (views against forward rays): the sphere's
    # intensity is near uniform, the 15 degree gamma quadrature and 16 px views good to ~2 %
    assert abs(run.result.flux_out / (ref * 900.0) - 1) < 0.03, (run.result.flux_out, ref * 900.0)
    assert run.scene is None


def test_without_the_cover_nothing_gets_out():
    # the same globe without its transmittance (an opaque diffuse shell): the optics path is not
    # taken (a Lambertian scene), and the closed form says 0 leaves: the transmitted path matters
    scene, ref, _ = _covered_scene(tau=0.0)
    assert not scene.has_optics and ref == 0.0
    assert _covered_scene()[1] > 0.8


@pytest.mark.slow
def test_photometry_command_writes_the_files(tmp_path):
    _, ref, (lamp, globe) = _covered_scene()
    _write_obj(tmp_path / "lamp.obj", lamp)
    _write_obj(tmp_path / "globe.obj", globe)
    (tmp_path / "s.toml").write_text(
        'unit = "m"\n[[object]]\nname = "Lamp"\nmesh = "lamp.obj"\nrole = "emitter"\nflux_lm = 900\n'
        '[[object]]\nname = "Globe"\nmesh = "globe.obj"\nrole = "receiver"\nreflectance = 0.45\n'
        'transmittance = 0.5\n')
    out = tmp_path / "g"
    cmd = [sys.executable, "-m", "solver", "photometry", "--scene", str(tmp_path / "s.toml"), "--c-step", "30",
           "--gamma-step", "15", "--resolution", "16", "--ies", str(out) + ".ies", "--ldt", str(out) + ".ldt",
           "--json", str(out) + ".json"]
    exts = ["ies", "ldt", "json"]
    if importlib.util.find_spec("matplotlib") is not None:  # the polar plot (not in the numpy 2 venv)
        cmd += ["--png", str(out) + ".png"]
        exts.append("png")
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    for ext in exts:
        assert (tmp_path / f"g.{ext}").stat().st_size > 0
    doc = json.loads((tmp_path / "g.json").read_text())
    assert doc["method"] == "optics"
    assert abs(doc["light_output_ratio"] - ref) < 5e-3 + 6e-4


def _tube_scene(specular=0.8, d=50.0, th=(0.0, 10.0, 25.0, 40.0), ph=(0.0, 30.0, 15.0, 60.0)):
    """The mirror tube of test_optics.py (a Lambertian floor, L = 1, between four mirror walls) as a
    scene: the floor an emitter (flux pi x area W), the walls occluders with `specular`; grid
    points at distance d in the directions (theta, phi), facing the tube."""
    from solver.core.scene import Grid
    w, h = 0.1, 0.25
    x = w / 2

    def quad(name, a, b, c, e):
        return Mesh(np.array([a, b, c, e], float), np.array([[0, 1, 2], [0, 2, 3]]), None, name)

    floor = quad("Floor", [-x, -x, 0], [x, -x, 0], [x, x, 0], [-x, x, 0])
    walls = [([-x, -x, 0], [-x, x, 0], [-x, x, h], [-x, -x, h]), ([x, -x, 0], [x, -x, h], [x, x, h], [x, x, 0]),
             ([-x, -x, 0], [-x, -x, h], [x, -x, h], [x, -x, 0]), ([-x, x, 0], [x, x, 0], [x, x, h], [-x, x, h])]
    objs = [SceneObject("Floor", floor, role="emitter", flux_w=math.pi * w * w)]
    objs += [SceneObject(f"Wall{i}", quad(f"Wall{i}", *q), role="occluder", specular=specular or None)
             for i, q in enumerate(walls)]
    t, p = np.radians(th), np.radians(ph)
    dirs = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], 1)
    centre = np.array([0, 0, h])  # the opening: the far field's centre for these distances
    grid = Grid("Far", centre + d * dirs, -dirs)
    ref = np.array([ro.mirror_channel_intensity(a, b, w, h, 0.8, 0.8) for a, b in zip(t, p)]) / d ** 2
    return Scene(objects=objs, grids=[grid]), ref


@pytest.mark.slow
def test_scene_grid_lit_through_mirrors():
    """E on far grid points = I(direction) / d^2 (closed form). Tolerance 1 %: the far field's error
    at a finite distance is set by the images' structure, not (size / d)^2: seen from d on the axis
    the rays through the opening tilt by up to w / 2d and those that meet a wall (a share of about
    2 h w / (d w) ... ) lose 1 - rho; measured 2.2 % low at d = 5 m, so d = 50 m (about 0.2 %); the
    caps' cells (accuracy 0.001) 1e-3 (measured: 0.19 % at most). Without the mirrors' specular the images are missing:
    20-60 % low (checked below)."""
    scene, ref = _tube_scene()
    res = api.scene(scene=scene, settings=SolveSettings(accuracy=0.001))
    e = res.result.grids[0].e
    np.testing.assert_allclose(e, ref, rtol=0.005)
    est = res.result.decisions["luminaires"]["Floor"]["error_estimate"]
    assert np.abs(e / ref - 1).max() <= 3 * est["max"] + 2e-3, (e / ref - 1, est)  # the estimate is honest
    plain, _ = _tube_scene(specular=0.0)  # black walls: no images (and no optics: the stages alone)
    e0 = api.scene(scene=plain, settings=SolveSettings(accuracy=0.005)).result.grids[0].e
    assert (np.abs(e0[1:] / ref[1:] - 1) > 0.1).all(), (e0, ref)


def test_a_mirror_in_no_luminaire_is_refused(tmp_path):
    """A mirror on a wall far from every lamp: one error: line naming it, exit 2, nothing written."""
    lamp = _sphere(0.02, 1, "Lamp")
    _write_obj(tmp_path / "lamp.obj", lamp)
    (tmp_path / "wall.obj").write_text("v 3 -1 -1\nv 3 1 -1\nv 3 1 1\nv 3 -1 1\nf 1 2 3\nf 1 3 4\n")
    (tmp_path / "s.toml").write_text(
        'unit = "m"\n[[object]]\nname = "Lamp"\nmesh = "lamp.obj"\nrole = "emitter"\nflux_lm = 900\n'
        '[[object]]\nname = "Mirror"\nmesh = "wall.obj"\nrole = "receiver"\nspecular = 0.9\n')
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "solver", "scene", str(tmp_path / "s.toml"), "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 2, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "'Mirror'" in lines[0] and "luminaire" in lines[0], p.stderr
    assert "Traceback" not in p.stderr and not out.exists()


@pytest.mark.slow
def test_the_accuracy_governs_the_caps():
    """The mirror tube's far points at accuracy 0.005: the caps' pilot (16 cells, extrapolated as
    N^-1.5) chose 57 cells, where the estimate was 0.94 % RMS and the actual error up to 1.4 %; the
    run now measures its own rate and goes on (radiosity/luminaires.py, optics_gather.
    refined_resolution). Bound: the accuracy plus the far field's 0.2 % at d = 50 m
    (test_scene_grid_lit_through_mirrors); the estimate within the accuracy. An accuracy the
    largest cap (256 cells) cannot give is said in a warning."""
    scene, ref = _tube_scene()
    res = api.scene(scene=scene, settings=SolveSettings(accuracy=0.005))
    e = res.result.grids[0].e
    est = res.result.decisions["luminaires"]["Floor"]["error_estimate"]
    assert np.abs(e / ref - 1).max() <= 0.005 + 0.002, (e / ref - 1, est)
    assert est["rms"] <= 0.005 and not api.decision_warnings(res.result.decisions)
    tight = api.scene(scene=scene, settings=SolveSettings(accuracy=2e-4))
    warnings = api.decision_warnings(tight.result.decisions)
    assert len(warnings) == 1 and "accuracy 0.0002 is not met" in warnings[0], warnings
