"""`photometry --scene`: a luminaire's intensity table from a solved scene (lamps at their exitance,
every other surface at its radiosity; solves/photometry.scene_photometry).

References: (1) the scene's own escaped flux, a second computation of the same quantity by other
means (the exchange's hemicubes and the lamp side's item buffers against the table's orthographic
views and its quadrature); (2) with rho = 0 the plain photometry of the lamp with the reflector as
an occluder (compute_photometry), which needs no radiosity at all."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from solver.core.lamps import box
from solver.core.mesh import Mesh
from solver.core.scene import Scene, SceneObject, SolveSettings
from solver.solves.photometry import compute_photometry, scene_photometry
from solver.solves.radiosity import solve_scene

STEPS = {"c_step_deg": 15.0, "gamma_step_deg": 7.5}
ROOT = Path(__file__).resolve().parent.parent


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "solver", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


def cup() -> Mesh:
    """An inward-facing 10 x 10 x 6 cm box open at the bottom: a reflector around the lamp."""
    b = box((-0.05, -0.05, -0.03), (0.05, 0.05, 0.03), inward=True, name="Reflector")
    bottom = np.all(b.vertices[b.triangles][:, :, 2] < -0.029, axis=1)
    return Mesh(b.vertices, b.triangles[~bottom], None, "Reflector")


def luminaire(rho: float) -> Scene:
    lamp = box((-0.01, -0.01, -0.005), (0.01, 0.01, 0.005), name="Lamp")
    return Scene(objects=[SceneObject("Lamp", lamp, "emitter", flux_lm=100.0),
                          SceneObject("Reflector", cup(), "receiver", reflectance=rho, patch_size_m=0.01)])


def _solve(sc):
    return solve_scene(sc, SolveSettings(method="hemicube", resolution=64, exchange_resolution=64,
                                         tolerance=1e-5, lamp_samples=0))


@pytest.mark.slow
def test_flux_out_is_the_scenes_escaped_flux():
    """Tolerance 2 % of the escaped flux: the hemicube 64 exchange's factors are within about 1 %
    (the delta form factors' pixel error at 64 on patches a few pixels wide, Cohen &
    Greenberg 1985), the table's quadrature on C 15 / gamma 7.5 degrees and its resolution
    (tolerance 0.005 of I_max) add well under 1 %; the residual (1e-5 of 100 lm) is negligible."""
    sc = luminaire(0.8)
    sres = _solve(sc)
    r = scene_photometry(sc, sres, tolerance=0.005, **STEPS)
    assert r.unit == "cd" and r.flux_emitted == pytest.approx(100.0)
    assert r.flux_out == pytest.approx(sres.escaped_flux, rel=0.02), (r.flux_out, sres.escaped_flux)
    # the reflector's light counts: without it (rho 0) less leaves
    dark = scene_photometry(luminaire(0.0), _solve(luminaire(0.0)), tolerance=0.005, **STEPS)
    assert dark.flux_out < 0.9 * r.flux_out


@pytest.mark.slow
def test_black_reflector_is_the_lamp_with_an_occluder():
    """rho = 0: every patch's radiosity is 0 and the table is the lamp's with the reflector as an
    occluder. Tolerance 1 % of I_max per direction: the two renders differ only in their pixel grids
    (the bounding sphere of the lamp against the whole luminaire's), both at 1/256 of it and below."""
    sc = luminaire(0.0)
    r = scene_photometry(sc, _solve(sc), resolution=256, **STEPS)
    ref = compute_photometry(sc.objects[0].mesh, flux_lm=100.0, occluders=(sc.objects[1].mesh,),
                             resolution=256, **STEPS)
    assert np.abs(r.intensity_cd - ref.intensity_cd).max() <= 0.01 * ref.max_intensity_cd
    assert r.flux_out == pytest.approx(ref.flux_out, rel=0.01)


@pytest.mark.slow
def test_cli_scene_sources(tmp_path):
    """--scene alone, or --emitter with a flux: anything else is one error line, exit 2, no file."""
    from solver.formats.meshio import write_obj
    sc = luminaire(0.8)
    write_obj(tmp_path / "lamp.obj", sc.objects[0].mesh)
    write_obj(tmp_path / "cup.obj", sc.objects[1].mesh)
    (tmp_path / "lum.toml").write_text(
        'unit = "m"\n[solve]\nmethod = "hemicube"\nresolution = 32\nexchange_resolution = 32\n'
        '[[object]]\nname = "Lamp"\nmesh = "lamp.obj"\nrole = "emitter"\nflux_lm = 100\n'
        '[[object]]\nname = "Reflector"\nmesh = "cup.obj"\nrole = "receiver"\nreflectance = 0.8\n'
        'patch_size = 0.02\n')
    ies, js = tmp_path / "l.ies", tmp_path / "l.json"
    for extra in (["--scene", tmp_path / "lum.toml", "--emitter", tmp_path / "lamp.obj"],
                  ["--scene", tmp_path / "lum.toml", "--flux-lm", "100"], []):
        r = run_cli("photometry", *extra, "--ies", ies, "--c-step", "30", "--gamma-step", "15")
        assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and r.stderr.startswith("error:"), r.stderr
        assert not ies.exists()
    r = run_cli("photometry", "--scene", tmp_path / "lum.toml", "--ies", ies, "--json", js, "--c-step", "30",
                "--gamma-step", "15", "--workers", "1", "--quiet")
    assert r.returncode == 0, r.stderr
    import json
    doc = json.loads(js.read_text())
    assert doc["flux_out"] == pytest.approx(doc["scene"]["escaped_flux"], rel=0.05)  # coarse: 32 px
    assert doc["light_output_ratio"] > 0 and "light output ratio" in r.stdout
    assert ies.read_text().startswith("IES:LM-63-2019")
