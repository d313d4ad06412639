"""The whole answer's error budget (issue 22): the receivers' patches' direct light at a looser
accuracy than the grid points' (solves/radiosity/direct.patch_accuracy), and the exchange's levels'
Richardson estimate (levels.richardson), with their entries in the scene's error estimate.

References and tolerances:
- the patches' share: the same scene solved twice, the patches at PATCH_ACCURACY_FACTOR x the accuracy
  (the default) and at the accuracy itself (PATCH_ACCURACY_FACTOR = 1); the grid points run alone at the
  same settings in both (their E_direct is identical), the exchange on the reported patches (LEVEL 1),
  so the grid's E differs only by what the patches' direct error passes to E_indirect. That difference
  (RMS relative to E) must be within the estimate the default run reports for it
  (error_estimate.patches_direct.rms), and that estimate at most 10 x it (not vacuous).
- richardson: for E(h) = E0 + C h^p exactly, two levels' difference x h2^p / (h1^p - h2^p) is the
  finer level's error exactly (to rounding).
"""
from __future__ import annotations

import numpy as np
import pytest

from solver.core.lamps import spiral_cfl
from solver.core.scene import SceneObject, SolveSettings
from solver.solves.radiosity import direct as direct_mod
from solver.solves.radiosity import levels, solve_scene
from solver.solves.radiosity.levels import ORDER, richardson

from test_radiosity import room_scene


def _scene():
    lamp = spiral_cfl(segments_around=8, segments_per_turn=16).transformed(offset=(1.5, 1.5, 2.0))
    sc = room_scene(patch=0.3, table=True, lamps=())
    sc.objects.insert(0, SceneObject("Spiral", lamp, "emitter", flux_lm=1000.0))
    return sc


@pytest.mark.slow
def test_the_patches_run_looser_and_the_estimate_covers_what_reaches_the_points(monkeypatch):
    monkeypatch.setattr(levels, "LEVEL", 1)
    sc = _scene()
    acc = 0.01
    r = solve_scene(sc, SolveSettings(accuracy=acc))
    dec = r.decisions["emitters"]["Spiral"]
    assert dec["patches"]["accuracy"] == pytest.approx(direct_mod.PATCH_ACCURACY_FACTOR * acc)
    assert dec["tolerance"] == acc  # the grid points at the accuracy
    monkeypatch.setattr(direct_mod, "PATCH_ACCURACY_FACTOR", 1.0)
    ref = solve_scene(sc, SolveSettings(accuracy=acc))
    assert ref.decisions["emitters"]["Spiral"]["patches"]["method"] != dec["patches"]["method"]
    g, g_ref = r.grids[0], ref.grids[0]
    np.testing.assert_array_equal(g.e_direct, g_ref.e_direct)
    diff = float(np.sqrt(np.mean((g.e / g_ref.e - 1.0) ** 2)))
    est = r.error_estimate["patches_direct"]
    print(f"patches at {dec['patches']['method']}: the grid moved {100 * diff:.4f} % RMS, estimated {100 * est['rms']:.4f} %")
    assert diff <= est["rms"] <= 10 * diff, (diff, est)
    assert r.error_estimate["rms"] >= est["rms"]


def test_without_grid_points_the_patches_are_reported_at_the_accuracy():
    sc = _scene()
    sc.grids.clear()
    r = solve_scene(sc, SolveSettings(accuracy=0.05, indirect=False))
    assert "patches" not in r.decisions["emitters"]["Spiral"]
    assert r.error_estimate["patches_direct"] is None


@pytest.mark.parametrize("h1,h2", [(0.8, 0.6), (0.5, 0.25), (0.33, 0.3)])
def test_richardson_is_exact_for_a_power_law(h1, h2):
    e0, c = 7.0, 0.37
    e = lambda h: e0 + c * h ** ORDER  # noqa: E731
    assert richardson(e(h1) - e(h2), h1, h2) == pytest.approx(e(h2) - e0, rel=1e-12)
    assert richardson(1.0, 0.5, 0.5) == float("inf")
