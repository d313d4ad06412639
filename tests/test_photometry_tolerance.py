"""photometry --tolerance (issue 11 item 1 for photometry): the resolution picked for a target
relative RMS error of the intensity table (relative to I_max) meets it against a fine table.

Reference: the same table at resolution 256. Its own error, extrapolated as N^-1.5 from what was
measured at 96 on this lamp (0.11 % RMS against 512), is ~0.025 %: a twentieth of the tighter
target below, so the measured error is the chosen table's. The estimate must bound the error
(issue 11: at least the true error, at most 3 times it; measured here 1.6-2.4x).
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from solver import SolverError
from solver.core.lamps import stick_lamp
from solver.solves.photometry import compute_photometry

ROOT = Path(__file__).absolute().parent.parent
KW = dict(flux_lm=1000.0, c_step_deg=45, gamma_step_deg=15, symmetry="none")


@pytest.fixture(scope="module")
def lamp():
    return stick_lamp(2, segments_per_leg=6, segments_per_bend=4, segments_around=8)


@pytest.fixture(scope="module")
def reference(lamp):
    return compute_photometry(lamp, resolution=256, **KW).intensity_cd


@pytest.mark.slow
@pytest.mark.parametrize("tol", [0.02, 0.005])
def test_tolerance_is_met_and_bounded(lamp, reference, tol):
    r = compute_photometry(lamp, tolerance=tol, **KW)
    err = (r.intensity_cd - reference) / reference.max()
    rms = float(np.sqrt(np.mean(err ** 2)))
    assert rms <= tol
    est = r.error_estimate
    assert rms <= est["rms"] <= 3 * rms + 1e-4, (rms, est)
    assert est["max"] >= est["rms"] and "pilot" in est["method"]
    assert str(r.resolution) in r.decisions["resolution"]


def test_resolution_by_hand_is_kept_and_estimated(lamp):
    r = compute_photometry(lamp, tolerance=0.01, resolution=40, **KW)
    assert r.resolution == 40 and r.error_estimate["rms"] > 0
    assert compute_photometry(lamp, resolution=40, **KW).error_estimate["rms"] is None
    with pytest.raises(SolverError, match="tolerance"):
        compute_photometry(lamp, tolerance=2.0, **KW)


@pytest.mark.slow
def test_cli_tolerance(tmp_path, lamp):
    from solver.formats.meshio import write_obj
    write_obj(tmp_path / "lamp.obj", lamp)
    base = [sys.executable, "-m", "solver", "photometry", "--emitter", str(tmp_path / "lamp.obj"),
            "--flux-lm", "1000", "--c-step", "45", "--gamma-step", "15", "--no-distance", "--quiet"]
    r = subprocess.run(base + ["--tolerance", "0.02", "--ies", str(tmp_path / "a.ies"), "--json",
                               str(tmp_path / "a.json")], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "a.json").read_text())
    assert doc["error_estimate"]["rms"] <= 0.02 and doc["inputs"]["tolerance"] == 0.02
    assert "estimated table error" in r.stdout
    r = subprocess.run(base + ["--tolerance", "0.9", "--ies", str(tmp_path / "b.ies")], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "error:" in r.stderr and not (tmp_path / "b.ies").exists()


@pytest.mark.slow
def test_tolerance_out_of_reach_gives_the_top_and_a_warning():
    """A bright 1 cm cube on a dark 1 m plate (patch exitance 0 there), as the luminaire of
    `photometry --scene` is a small lamp in a large reflector: the table's window spans the plate,
    the cube covers a few pixels, and no resolution of the ladder reaches 0.5 % of I_max (measured:
    4.9 % estimated at 1024, the ladder's top; 0.6 % against 2048). The table is computed at the
    top of the ladder with its estimate, and decisions['warnings'] says so in one line. Before,
    the search returned the top silently (no warning)."""
    from solver.core.lamps import box
    from solver.core.mesh import Mesh
    from solver.core.constants import PHOTOMETRY_LADDER
    cube = box((-0.005, -0.005, 0.0), (0.005, 0.005, 0.01))
    plate = box((-0.5, -0.5, -0.02), (0.5, 0.5, -0.01))
    lum = Mesh(np.concatenate([cube.vertices, plate.vertices]),
               np.concatenate([cube.triangles, plate.triangles + 8]), None, "luminaire")
    m = np.r_[np.full(12, 1000.0), np.zeros(12)]
    r = compute_photometry(lum, patch_exitance=m, tolerance=0.005, c_step_deg=90, gamma_step_deg=45,
                           symmetry="none")
    assert r.resolution == PHOTOMETRY_LADDER[-1]
    assert 0.005 < r.error_estimate["rms"] <= r.error_estimate["max"] < 1.0
    w = r.decisions["warnings"]
    assert len(w) == 1 and "not reached within the ladder" in w[0] and "\n" not in w[0]
    assert np.isfinite(r.intensity_cd).all() and r.intensity_cd.max() > 0
