"""The exchange on coarser levels (solver/solves/radiosity/levels.py), on by default (levels.LEVEL
= None: the search at the grid points, or without them the pilot at a sample of the receivers'
patches): its reconstruction against an exact linear field, its conservation
against the closed enclosure's closed form, and its difference from the fine exchange against the
estimate it reports.

References and tolerances:
- reconstruct: E linear on a plane is reproduced exactly by the cluster mean plus the least-squares
  gradient (both exact for linear data) wherever the clamp to the neighbours' range does not act
  (interior clusters); asserted to 1e-7 relative (the fit's regularisation is 1e-9 of its trace); each cluster's flux is kept to rounding.
- closed cube of uniform rho, total flux Phi, area S: the area mean of E_indirect is
  rho Phi / (S (1 - rho)) (CIE 171:2006 5.8); on a level the receivers' E_indirect is gathered from the
  level's radiosity, and the mean closes like the fine shooting's: within the unshot residual's
  bracket (test_radiosity.py's test_closed_cube_area_mean_matches_closed_form).
"""
from __future__ import annotations

import numpy as np
import pytest

from solver.core.lamps import box
from solver.core.scene import Grid, Scene, SceneObject, SolveSettings
from solver.solves.radiosity import levels, solve_scene
from solver.solves.radiosity.levels import coarse_level, reconstruct
from solver.solves.radiosity.patches import patches_stage


def _cube(rho, patch):
    room = box((0, 0, 0), (4, 4, 4), True, "Room")
    return Scene([SceneObject("Lamp", box((1.99, 1.99, 1.99), (2.01, 2.01, 2.01), False, "Lamp"), "emitter",
                                      flux_lm=1e4),
                  SceneObject("Room", room, "receiver", reflectance=rho, patch_size_m=patch)])


def test_reconstruct_reproduces_a_linear_field_and_keeps_each_clusters_flux():
    sc = _cube(0.5, 0.25)  # 0.25 m patches (each face's two triangles cut 23 x 23), clusters of 1 m
    s = patches_stage(sc, SolveSettings())
    lv = coarse_level(s, 4)
    n = s.n_pat
    c, a = s.pat.centroids[:n], s.pat.areas[:n]
    e_true = 3.0 + 0.7 * c[:, 0] - 0.4 * c[:, 1] + 0.2 * c[:, 2]
    flux_c = np.bincount(lv.cluster, weights=e_true * a, minlength=len(lv.pat.areas))
    flux_f = reconstruct(lv, s.pat, flux_c, n)
    np.testing.assert_allclose(np.bincount(lv.cluster, weights=flux_f, minlength=len(flux_c)), flux_c, rtol=1e-12)
    # interior clusters: every centroid of the cluster at least one coarse patch (1 m) from its face's edges
    x = lv.pat.centroids[lv.cluster]
    interior = ((np.minimum(x, 4.0 - x) > 1.0 - 1e-9) | (np.abs(x - 0.0) < 1e-9) | (np.abs(x - 4.0) < 1e-9)).all(1)
    assert interior.sum() > 0.2 * n
    np.testing.assert_allclose((flux_f / a)[interior], e_true[interior], rtol=1e-7)


@pytest.mark.parametrize("rho", [0.5, 0.8])
def test_a_level_keeps_the_closed_cubes_mean(monkeypatch, rho):
    monkeypatch.setattr(levels, "LEVEL", 4)  # 0.5 m patches (1,728) shot from 2 m ones (108)
    r = solve_scene(_cube(rho, 0.5), SolveSettings(lamp_samples=0, accuracy=0.01))
    ex = r.decisions["exchange"]
    assert ex["levels"]["chosen_factor"] == 4 and ex["levels"]["steps"][0]["shooting_patches"] == 108
    rec = r.receivers[0]
    s = rec.areas.sum()
    exact_ind = rho * 1e4 / (s * (1 - rho))
    mean_ind = float((rec.e_indirect * rec.areas).sum() / s)
    low = (r.residual_flux / (1 - rho) + abs(r.balance_error) + r.escaped_flux) / ((1 - rho) * s)
    assert exact_ind - low - 1e-9 * exact_ind <= mean_ind <= exact_ind + abs(r.balance_error) / s + 1e-9 * exact_ind
    assert abs(r.balance_error) < 1e-9 * 1e4


@pytest.mark.slow
def test_the_search_estimates_the_difference_from_the_fine_exchange(monkeypatch):
    """The search (LEVEL None) on the cube at 0.5 m patches (1,728 patches; LEVEL_MIN_SHOOTERS set to
    100 so that it starts at factor 4, 108 shooting patches) with 25 grid points facing up 1 m above
    the floor, accuracy 0.02 (budget 0.6 x 0.02 = 0.012). Asserted as the honesty rule
    (test_radiosity's test_accuracy_picks_the_resolution_and_its_estimate_is_honest): against the
    fine exchange (LEVEL 1) the chosen level's grid E errs by at most its estimate (the Richardson
    estimate of decisions.exchange.levels) and by at least a third of it; its max by at most
    estimate_max; the scene's estimate covers the indirect part."""
    sc = _cube(0.8, 0.5)
    xs = np.linspace(0.8, 3.2, 5)
    gp = np.array([[x, y, 1.0] for y in xs for x in xs])
    sc.grids.append(Grid("Work", gp, np.tile([0.0, 0.0, 1.0], (len(gp), 1))))
    monkeypatch.setattr(levels, "LEVEL_MIN_SHOOTERS", 100)
    monkeypatch.setattr(levels, "LEVEL", 1)
    fine = solve_scene(sc, SolveSettings(accuracy=0.02))
    monkeypatch.setattr(levels, "LEVEL", None)
    r = solve_scene(sc, SolveSettings(accuracy=0.02))
    lv = r.decisions["exchange"]["levels"]
    assert lv["chosen_factor"] > 1 and lv["steps"][0]["factor"] == 4, lv
    rel = r.grids[0].e / fine.grids[0].e - 1.0
    true = float(np.sqrt(np.mean(rel ** 2)))
    print(f"levels {[st['factor'] for st in lv['steps']]}: chosen {lv['chosen_factor']}, estimate "
          f"{100 * lv['estimate']:.3f} % (max {100 * lv['estimate_max']:.3f} %), true {100 * true:.3f} % "
          f"(max {100 * float(np.abs(rel).max()):.3f} %)")
    assert true <= lv["estimate"] <= 3.0 * max(true, 1e-4)
    assert lv["estimate_max"] >= float(np.abs(rel).max())
    est = r.error_estimate
    assert est["indirect_estimate"] == lv["estimate"] and "E_indirect" in est["covers"]
    assert est["rms"] >= lv["estimate"]


@pytest.mark.slow
def test_without_grid_points_the_pilot_keeps_a_level_within_its_estimate(monkeypatch):
    """test_radiosity's room (panel lamp, table) at 0.2 m patches without its grid, accuracy 0.05: the
    receivers' patches are reported, and the pilot (levels._pilot: the two coarsest levels, 6 and 3,
    compared at 256 sampled patches as they would gather from each) keeps level 3 when its Richardson
    estimate is within the exchange's share (0.6 x 0.05). Against the fine exchange at the same
    accuracy (LEVEL 1: the same direct light, so E differs by E_indirect only), the RMS over all
    5,136 patches is at most the estimate and at least a third of it (the honesty rule of
    test_the_search_estimates_the_difference_from_the_fine_exchange). Measured: estimate 2.5 %,
    true 1.8 %. The max is not asserted: the sample's largest difference (15 %) is below the
    patches' (21 % at a corner; 99th percentile 6.4 %), as README's Limits says."""
    from test_radiosity import room_scene
    sc = room_scene(patch=0.2)
    sc.grids.clear()
    monkeypatch.setattr(levels, "LEVEL", 1)
    fine = solve_scene(sc, SolveSettings(accuracy=0.05), workers=2)
    monkeypatch.setattr(levels, "LEVEL", None)
    r = solve_scene(sc, SolveSettings(accuracy=0.05), workers=2)
    lv = r.decisions["exchange"]["levels"]
    assert lv["plan"].startswith("the pilot") and lv["chosen_factor"] > 1, lv
    assert lv["measured_at"].startswith("256 of the receivers'"), lv["measured_at"]
    assert lv["max_over_a_sample"] and "pilot's sample" in r.error_estimate["not_covered"]
    e = np.concatenate([s.e for s in r.receivers])
    rel = e / np.concatenate([s.e for s in fine.receivers]) - 1.0
    true = float(np.sqrt(np.mean(rel ** 2)))
    print(f"pilot {[st['factor'] for st in lv['steps']]}: chosen {lv['chosen_factor']}, estimate "
          f"{100 * lv['estimate']:.3f} %, true {100 * true:.3f} % (max {100 * float(np.abs(rel).max()):.2f} %)")
    assert true <= lv["estimate"] <= 3.0 * true
    est = r.error_estimate
    assert est["indirect_estimate"] == lv["estimate"] and "E_indirect" in est["covers"]


def test_without_grid_points_a_strict_accuracy_runs_the_reported_patches(monkeypatch):
    """The cube at 0.5 m patches without grid points, accuracy 0.005 (the pilot allowed at this size:
    LEVEL_MIN_SHOOTERS 100, PILOT_COST 0.5): the pilot's levels 4 and 2 do not meet the budget, so
    the reported patches run, bit-identical to the exchange without levels (LEVEL 1: a Run does not
    depend on the levels before it), and the pilot's estimate, scaled to their patch size, is the
    scene's estimate of the indirect part."""
    sc = _cube(0.8, 0.5)
    monkeypatch.setattr(levels, "LEVEL_MIN_SHOOTERS", 100)
    monkeypatch.setattr(levels, "PILOT_COST", 0.5)
    monkeypatch.setattr(levels, "LEVEL", 1)
    fine = solve_scene(sc, SolveSettings(accuracy=0.005))
    assert fine.error_estimate["indirect_estimate"] is None
    monkeypatch.setattr(levels, "LEVEL", None)
    r = solve_scene(sc, SolveSettings(accuracy=0.005))
    lv = r.decisions["exchange"]["levels"]
    assert [st["factor"] for st in lv["steps"]] == [4, 2, 1] and lv["chosen_factor"] == 1, lv
    np.testing.assert_array_equal(r.receivers[0].e, fine.receivers[0].e)
    h2, h1 = lv["steps"][1]["effective_patch_m"], lv["steps"][2]["effective_patch_m"]
    assert lv["estimate"] == pytest.approx(lv["steps"][1]["estimate"] * h1 / h2, rel=1e-12)
    assert r.error_estimate["indirect_estimate"] == lv["estimate"] > 0


@pytest.mark.slow
def test_on_a_level_the_receivers_patches_gather_smoothly(monkeypatch):
    """test_radiosity's room (panel lamp, table, grid) at 0.3 m patches, accuracy 0.01: the search
    runs on coarser levels, and the receivers' patches gather from the chosen level's patches and
    radiosity (gather._level_gather). Their E must be within the patches' share of the budget of the
    fine exchange's (LEVEL 1): RMS over every receiver patch <= PATCH_ACCURACY_FACTOR x accuracy
    (4 %). Measured 0.78 % RMS (5.8 % max, at the table's edge); the level's received flux per patch,
    which the receivers took before, is 16 % RMS (88 % max) off: its few bright shooters' pixel aliasing."""
    from solver.solves.radiosity import direct as direct_mod
    from test_radiosity import room_scene
    sc = room_scene(patch=0.3)
    monkeypatch.setattr(levels, "LEVEL", 1)
    fine = solve_scene(sc, SolveSettings(accuracy=0.01))
    monkeypatch.setattr(levels, "LEVEL", None)
    r = solve_scene(sc, SolveSettings(accuracy=0.01))
    assert r.decisions["exchange"]["levels"]["chosen_factor"] > 1
    e = np.concatenate([s.e for s in r.receivers])
    e_fine = np.concatenate([s.e for s in fine.receivers])
    rms = float(np.sqrt(np.mean((e / e_fine - 1.0) ** 2)))
    assert rms <= direct_mod.PATCH_ACCURACY_FACTOR * 0.01, rms


@pytest.mark.slow
def test_the_grid_points_take_the_last_probes_gather(monkeypatch):
    """The search gathers E_indirect at the grid points at every level (its probe); the final gather
    takes the last probe's instead of gathering the same rows again (gather._final_gather, known):
    the grid's E must be identical to the one gathered again (the same radiosity, targets,
    resolution and blocks), and the final gather must not call the item buffer at the grid points."""
    from solver.solves.radiosity import gather as gather_mod
    from test_radiosity import room_scene
    sc = room_scene(patch=0.3)
    calls = []
    real = gather_mod.gather_job
    monkeypatch.setattr(gather_mod, "gather_job", lambda job: calls.append(len(job.points)) or real(job))
    r = solve_scene(sc, SolveSettings(accuracy=0.01))
    assert r.decisions["exchange"]["levels"]["chosen_factor"] > 1
    reused = list(calls)
    final = gather_mod._final_gather
    monkeypatch.setattr(gather_mod, "_final_gather", lambda *a: final(*a[:9], None))
    calls.clear()
    again = solve_scene(sc, SolveSettings(accuracy=0.01))
    np.testing.assert_array_equal(r.grids[0].e, again.grids[0].e)
    n = len(sc.grids[0].points)
    assert sum(calls) - sum(reused) == n, (reused, calls)  # once more at the grid points, no more
