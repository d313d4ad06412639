"""Accuracy the user asks for, on any lamp: open meshes closed by lids, the tolerance-driven choice of
method and resolution (solver/accuracy/resolution.py) and its error estimate.

References are independent of the code under test: the same lamp closed by its own (dark) end caps
for the lids; converged high-resolution runs whose own convergence is measured in the test for the
tolerance (their change from the next resolution down must be below a tenth of the tolerance).
"""
import numpy as np
import pytest

import solver.formfactors.context as context
from solver.core.lamps import desk_grid_points, spiral_cfl, stick_lamp, tube_mesh
from solver.core.mesh import Mesh, cap_holes, edge_topology, boundary_loops, is_closed
from solver.solves.direct import compute_irradiance


def around(radius, n=24, seed=1):
    """n receivers on a sphere of the given radius about the lamp centre, facing it: some above the
    lamp, looking at its open tube ends."""
    d = np.random.default_rng(seed).normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    return radius * d, -d


# ---------------------------------------------------------------------------------------------
# open meshes: lids on the holes


@pytest.mark.parametrize("make, holes", [(lambda c: stick_lamp(3, capped=c, segments_per_leg=8,
                                                               segments_per_bend=6, segments_around=12), 6),
                                         (lambda c: spiral_cfl(capped=c, segments_per_turn=22,
                                                               segments_around=12), 2)])
def test_lids_close_an_open_lamp(make, holes):
    opened = make(False)
    top = edge_topology(opened)
    assert len(boundary_loops(top)) == holes
    lids, why = cap_holes(opened)
    assert why == "" and len(lids.triangles) == 12 * holes
    both = Mesh(np.concatenate([opened.vertices, lids.vertices]),
                np.concatenate([opened.triangles, lids.triangles + len(opened.vertices)]))
    assert is_closed(both)
    # the lids are the caps the closed lamp has (fans of the same rings around the same centres)
    closed = make(True)
    ztop = closed.vertices[:, 2].max()
    assert np.allclose(lids.vertices[:, 2], ztop, atol=1e-12)
    area = lambda m: 0.5 * np.linalg.norm(np.cross(m.corners[:, 1] - m.corners[:, 0],  # noqa: E731
                                                   m.corners[:, 2] - m.corners[:, 0]), axis=1).sum()
    caps = np.abs(closed.corners[:, :, 2] - ztop).max(1) < 1e-12
    assert area(lids) == pytest.approx(area(Mesh(closed.vertices, closed.triangles[caps])), rel=1e-12)


def test_lids_refused_where_they_would_change_the_answer():
    # a straight tube open at both ends: a ray can pass through it, so no lids
    c = np.stack([np.zeros(5), np.zeros(5), np.linspace(0, 0.1, 5)], 1)
    assert cap_holes(tube_mesh(c, 0.01, 12, capped=False))[1].startswith("a ray could pass")
    # a flat sheet: a lid would lie on it
    sheet = Mesh(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]]), np.array([[0, 1, 2], [0, 2, 3]]))
    assert cap_holes(sheet)[0] is None
    # a warped hole is not capped
    bent = tube_mesh(np.stack([np.zeros(5), np.zeros(5), np.linspace(0, 0.1, 5)], 1), 0.01, 12, capped=False)
    v = bent.vertices.copy()
    v[:12, 2] += 0.003 * np.cos(np.arange(12))  # the first ring no longer planar
    lids, why = cap_holes(Mesh(v, bent.triangles))
    assert lids is None


@pytest.mark.parametrize("method, res", [("focused", 48), ("hemicube", 96)])
def test_open_capped_and_closed_give_the_same_answers(method, res, monkeypatch):
    """Three ways to compute the open 3U stick: with lids (default), without (back faces rasterised
    as blockers, CAP_HOLES off), and the closed lamp whose end caps emit nothing (patch exitance 0):
    all see the same emitting surface, so they must agree to within rounding, on receivers all
    around the lamp (above it too, looking into the holes) and on a desk below. The lidded run must
    also report its lids in decisions."""
    kw = dict(segments_per_leg=8, segments_per_bend=6, segments_around=12)
    closed, opened = stick_lamp(3, **kw), stick_lamp(3, capped=False, **kw)
    ztop = closed.vertices[:, 2].max()
    dark = np.where(np.abs(closed.corners[:, :, 2] - ztop).max(1) < 1e-12, 0.0, 1.0)
    r = np.linalg.norm(closed.vertices, axis=1).max()
    p1, n1 = around(3 * r)
    p2, n2 = desk_grid_points(nx=4, ny=4)
    p, n = np.vstack([p1, p2]), np.vstack([n1, n2])
    ref = compute_irradiance(closed, p, n, patch_exitance=dark, method=method, resolution=res)
    lid = compute_irradiance(opened, p, n, exitance_w_m2=1.0, method=method, resolution=res)
    monkeypatch.setattr(context, "CAP_HOLES", False)
    raw = compute_irradiance(opened, p, n, exitance_w_m2=1.0, method=method, resolution=res)
    assert (ref.irradiance > 0).all()
    # tolerance: the same pixels win in all three (lids and caps are the same triangles, back faces
    # never beat a front face); 1e-9 relative leaves room for summation order only
    assert np.abs(lid.irradiance / ref.irradiance - 1).max() < 1e-9
    assert np.abs(raw.irradiance / ref.irradiance - 1).max() < 1e-9
    assert "closed by 72 non-emitting lid triangles" in lid.decisions["emitter_holes"]
    assert raw.decisions["emitter_holes"].startswith("left open")
    assert lid.decisions["emitter_closed"] is False


# ---------------------------------------------------------------------------------------------
# --tolerance: auto meets it, and its error estimate bounds the error

from solver.core.lamps import ZOO  # noqa: E402
from solver.accuracy.resolution import choose_resolution, near_mask  # noqa: E402
from solver.formfactors.context import build_context  # noqa: E402


def zoo_receivers(lamp):
    """25 desk points 0.5 m below, 2 at 3 m (below and to the side), 3 near the lamp (1 cm beyond
    its bounding sphere, facing its centre): receivers from 1 cm to 3 m."""
    p, n = desk_grid_points(nx=5, ny=5)
    far = np.array([[0.0, 0.0, -3.0], [2.0, 1.0, -2.0]])
    c, r = build_context(lamp).offset, np.linalg.norm(lamp.vertices - build_context(lamp).offset, axis=1).max()
    dirs = np.array([[1.0, 0, 0], [0, -0.6, -0.8], [-0.7, 0.7, 0.1]])
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    near = c + (r + 0.01) * dirs
    pts = np.vstack([p, far, near])
    nrm = np.vstack([n, -far / np.linalg.norm(far, axis=1)[:, None], -dirs])
    return pts, nrm


def reference(lamp, p, n):
    """Converged reference: focused 256 far from the lamp, hemicube 512 near it; with its own change
    from the next resolution down (focused 128, hemicube 256), which bounds its error (the error
    falls as N^-1.5, so the reference's own error is about a third of that change)."""
    ctx = build_context(lamp)
    near = near_mask(ctx, p - ctx.offset)
    runs = {}
    for k, (fr, hr) in (("ref", (256, 512)), ("down", (128, 256))):
        runs[k] = compute_irradiance(lamp, p, n, exitance_w_m2=1.0, method="focused", resolution=fr,
                                     near_resolution=hr).irradiance
    change = np.sqrt(np.mean((runs["down"] / runs["ref"] - 1) ** 2))
    return runs["ref"], change, near


ZOO_DEFAULT = ["stick_3u_open", "spiral_2p5_side", "stick_2u_open_coarse"]  # the rest: bench/accuracy.py


@pytest.mark.slow
@pytest.mark.parametrize("name", ZOO_DEFAULT)
def test_auto_meets_the_tolerance_with_an_honest_estimate(name):
    """auto at tolerance 0.005 and 0.02 against the converged reference: the true RMS relative error
    is within the tolerance (plus the reference's own change, which the test also bounds), and the
    estimate is at least 0.8x the true error (the issue's >= 1x in 9 of 10 cases is counted over the
    whole zoo in bench/accuracy.py; here every case must be within 0.8x..3x) and at most 3x it."""
    lamp = ZOO[name]()
    p, n = zoo_receivers(lamp)
    ref, change, near = reference(lamp, p, n)
    assert near.sum() == 3 and change < 0.002  # its own error, about change / 2.8, is < 0.1 % (tolerance 0.5 %)
    for tol in (0.005, 0.02):
        r = compute_irradiance(lamp, p, n, exitance_w_m2=1.0, tolerance=tol)
        e = r.irradiance / ref - 1
        true = float(np.sqrt(np.mean(e ** 2)))
        est = r.error_estimate
        assert true <= tol + change, (name, tol, true, r.resolution, r.decisions)
        assert 0.8 * true <= est["rms"] <= 3 * true + change, (name, tol, true, est["rms"])
        assert est["max"] >= est["rms"] and "pilot" in est["method"]
        assert r.decisions["hemicube_receivers"] == 3 and r.decisions["tolerance"] == tol


def test_a_looser_tolerance_is_cheaper_and_a_convex_lamp_is_exact():
    lamp = ZOO["stick_3u_open"]()
    p, n = zoo_receivers(lamp)
    ctx = build_context(lamp)
    loose = choose_resolution(ctx, p, n, 0.02)
    tight = choose_resolution(ctx, p, n, 0.005)
    assert loose[1] < tight[1] and loose[3]["hemicube_resolution"] <= tight[3]["hemicube_resolution"]
    assert loose[2]["rms"] > tight[2]["rms"]
    # a closed convex box: nothing can hide anything, analytic is exact and the estimate says so
    v = np.array([[x, y, z] for x in (-.02, .02) for y in (-.02, .02) for z in (-.02, .02)])
    t = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    box = Mesh(v, t)
    assert is_closed(box)
    r = compute_irradiance(box, p[:5], n[:5], exitance_w_m2=1.0, tolerance=0.001)
    assert r.method == "analytic" and r.error_estimate["rms"] == 0.0


def test_resolution_by_hand_is_kept_and_estimated():
    lamp = stick_lamp(3, capped=False, segments_per_leg=8, segments_per_bend=6, segments_around=12)
    p, n = desk_grid_points(nx=3, ny=3)
    r = compute_irradiance(lamp, p, n, exitance_w_m2=1.0, method="focused", resolution=40)
    assert r.resolution == 40 and r.error_estimate["rms"] is None
    r = compute_irradiance(lamp, p, n, exitance_w_m2=1.0, method="focused", resolution=40, estimate_error=True)
    assert r.resolution == 40 and r.error_estimate["rms"] > 0
    from solver.core.errors import SolverError
    with pytest.raises(SolverError, match="tolerance"):
        compute_irradiance(lamp, p, n, exitance_w_m2=1.0, tolerance=0.9)


@pytest.mark.slow
def test_cli_tolerance_and_error_estimate(tmp_path):
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path
    from solver.formats.meshio import write_obj
    root = Path(__file__).resolve().parents[1]
    write_obj(tmp_path / "lamp.obj", stick_lamp(2, capped=False, leg_circle_radius_m=0.011, segments_per_leg=6,
                                                 segments_per_bend=4, segments_around=8))
    (tmp_path / "pts.csv").write_text("x,y,z,nx,ny,nz\n0,0,-0.5,0,0,1\n0.2,0,-0.5,0,0,1\n")
    env = {**os.environ, "PYTHONPATH": str(root)}
    base = [sys.executable, "-m", "solver", "irradiance", "--emitter", "lamp.obj", "--exitance-w-m2", "1",
            "--receivers", "pts.csv", "--out", "r.csv", "--json", "s.json"]
    proc = subprocess.run(base + ["--tolerance", "0.02"], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                          env=env)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "s.json").read_text())
    assert doc["error_estimate"]["rms"] <= 0.02 and doc["inputs"]["tolerance"] == 0.02
    assert doc["workers"] == 1  # 2 receivers do not pay for a second process
    assert doc["decisions"]["emitter_holes"].startswith("closed by")
    for bad in ("0", "abc", "0.9"):
        proc = subprocess.run(base[:-2] + ["--tolerance", bad], cwd=tmp_path, capture_output=True, text=True,
                              timeout=120, env=env)
        assert proc.returncode == 2 and proc.stderr.startswith("error:") and "Traceback" not in proc.stderr
    esc = subprocess.run([sys.executable, "-m", "solver", "escape", "--emitter", "lamp.obj", "--max-samples", "40",
                          "--tolerance", "0.02", "--json", "e.json"], cwd=tmp_path, capture_output=True, text=True,
                         timeout=120, env=env)
    assert esc.returncode == 0, esc.stderr
    edoc = json.loads((tmp_path / "e.json").read_text())
    assert edoc["error_estimate"]["sampling_part"] > 0 and edoc["error_estimate"]["rms"] >= \
        edoc["error_estimate"]["resolution_part"]


def test_hybrid_low_resolution_bias_on_the_3u_lamp_and_auto_avoids_it():
    """Documented limitation (README, Methods): hybrid tests a triangle smaller than a pixel at its
    centroid against the z-buffer at the pixel centre, where a neighbour on the same tube seen at a
    grazing angle is nearer, so such triangles count as hidden and hybrid is biased low at low
    resolution on lamps of many small triangles: on this lamp and desk -3.2 % mean at 32 and -0.6 %
    at 64 against the converged focused 256 (measured). auto never picks hybrid: here it runs focused
    and meets the tolerance."""
    lamp = ZOO["stick_3u"]()
    p, n = desk_grid_points(nx=4, ny=4)
    ref = compute_irradiance(lamp, p, n, exitance_w_m2=1.0, method="focused", resolution=256).irradiance
    e = compute_irradiance(lamp, p, n, exitance_w_m2=1.0, method="hybrid", resolution=32).irradiance / ref - 1
    assert e.mean() < -0.01  # the bias the docs state (if this fails, the bias is gone: update them)
    auto = compute_irradiance(lamp, p, n, exitance_w_m2=1.0, tolerance=0.005)
    assert auto.method == "focused"
    assert np.sqrt(np.mean((auto.irradiance / ref - 1) ** 2)) < 0.005


# ---------------------------------------------------------------------------------------------
# the one pilot / ladder search (solver/accuracy/search.py) and its error estimates
# (solver/accuracy/estimate.py)

from solver.accuracy.estimate import ErrorEstimate, combine  # noqa: E402
from solver.accuracy.search import Fit, Ladder, search  # noqa: E402
from solver.core.constants import HEMICUBE_LADDER, PHOTOMETRY_LADDER  # noqa: E402


def power_law(c, p=1.5):
    """A pilot whose estimate is exactly the error of the error model, e(N) = c N^-p."""
    calls = []

    def pilot(n):
        calls.append(n)
        return Fit(n, c * n ** -p, 2 * c * n ** -p)
    return pilot, calls


@pytest.mark.parametrize("c", [0.05, 0.5, 3.0, 40.0])
def test_search_finds_the_cheapest_resolution_of_an_exact_power_law(c):
    """Reference: the smallest ladder resolution with c N^-1.5 <= tol, computed directly. When the
    first pilot (64) misses, a second one measures the order (1.5 exactly here), so the search
    must find exactly that resolution; when the first meets, its extrapolation downward (order
    ORDER_DOWN = 1.75 > 1.5) is conservative: at least the true one, at most the pilot's."""
    tol = 0.005
    pilot, calls = power_law(c)
    found = search(pilot, 64, tol, Ladder(HEMICUBE_LADDER))
    true = next(r for r in HEMICUBE_LADDER if c * r ** -1.5 <= tol)
    if c * 64 ** -1.5 > tol:
        assert found.resolution == true and len(calls) == 2
        assert found.rms == pytest.approx(c * true ** -1.5, rel=1e-12)  # the measured order is exact
    else:
        assert true <= found.resolution <= 64 and calls == [64]
        assert c * found.resolution ** -1.5 <= found.rms <= tol
    assert found.met and all(n in HEMICUBE_LADDER for n in calls)


@pytest.mark.parametrize("ladder", [Ladder(HEMICUBE_LADDER), Ladder(PHOTOMETRY_LADDER, 1.5, 1.5, max_top=256)])
def test_search_out_of_reach_returns_the_top_with_its_honest_estimate(ladder):
    """A tolerance the ladder cannot reach (c 2048^-1.5 = 2.2 % > 0.5 %): the top of the ladder,
    met False, and the estimate there, which for this exact pilot is the true error c N^-1.5 (the
    pilots measured the order). Pilots only at ladder resolutions (at most max_top), at most
    MAX_PILOTS of them. The searches this replaced ran off the irradiance ladder here
    (IndexError)."""
    pilot, calls = power_law(2000.0)
    found = search(pilot, 64, 0.005, ladder)
    top = ladder.resolutions[-1]
    assert found.resolution == top and not found.met
    assert found.rms == pytest.approx(2000.0 * top ** -1.5, rel=1e-12)
    assert all(n in ladder.resolutions and n <= (ladder.max_top or top) for n in calls) and len(calls) <= 3


def test_combining_disjoint_groups_is_the_rms_over_all_receivers():
    """The one combination rule with receiver counts as weights: for groups that partition the
    receivers it must equal the RMS and max computed over all of them at once (the reference),
    to rounding; a part not estimated makes the whole not estimated."""
    rng = np.random.default_rng(4)
    groups = [rng.normal(0, s, k) for s, k in ((0.002, 30), (0.01, 7), (0.004, 120))]
    parts = [(len(g), ErrorEstimate(float(np.sqrt(np.mean(g ** 2))), float(np.abs(g).max()), "g")) for g in groups]
    both = combine(parts, "all")
    every = np.concatenate(groups)
    assert both.rms == pytest.approx(float(np.sqrt(np.mean(every ** 2))), rel=1e-12)
    assert both.max == float(np.abs(every).max()) and both.as_dict() == {"rms": both.rms, "max": both.max,
                                                                          "method": "all"}
    assert combine(parts + [(5, ErrorEstimate(None, None, "not estimated"))], "x").rms is None
    # the far field's near + far combination is the same rule
    from solver.solves.farfield import near_far_estimate as combine_estimates
    near, far = parts[0][1].as_dict(), {**parts[2][1].as_dict(), "count": 120}
    assert combine_estimates(near, 30, far, 120)["rms"] == combine(parts[::2], "").rms


# ---------------------------------------------------------------------------------------------
# tolerances the ladder cannot reach: the top of the ladder, its estimate and a warning (issue 20).
# Each of these ended in a traceback before (IndexError in accuracy._cheapest; then, for the cube,
# a 24 GB z-buffer in the rasteriser).

from pathlib import Path  # noqa: E402

from solver.core.lamps import box  # noqa: E402
from solver.formats.meshio import read_mesh, read_points_csv  # noqa: E402

SCENES = Path(__file__).absolute().parent.parent / "blend_scenes"


def floor_points():
    """Ten floor points 2.3 m below the bundled spiral, facing up."""
    p = np.column_stack([np.linspace(-1.0, 1.0, 10), np.zeros(10), np.full(10, -2.3)])
    return p, np.tile([0.0, 0.0, 1.0], (10, 1))


def assert_warned(r, tol, top=HEMICUBE_LADDER[-1]):
    w = r.decisions["warnings"]
    assert len(w) == 1 and "not reached within the ladder" in w[0] and "\n" not in w[0]
    assert r.resolution == top and r.decisions["near_tolerance_not_met"] == f"the ladder ends at {top}"
    assert np.isfinite(r.irradiance).all() and (r.irradiance > 0).all()
    assert tol < r.error_estimate["rms"] <= r.error_estimate["max"] < 1.0


@pytest.mark.slow
@pytest.mark.parametrize("tol", [0.005, 1e-4])
def test_hemicube_far_from_a_small_lamp_ends_at_the_top_of_its_ladder(tol):
    """The spiral 2.3 m above ten floor points, --method hemicube: the lamp covers a few pixels of
    each hemicube, so no resolution of the ladder reaches the tolerance. The estimate must still
    be honest: at least the true RMS error against focused 512 (which frames the lamp: its own
    error is a small fraction of the hemicube's; measured at 0.005: 0.62 % true against 1.5 %
    estimated)."""
    spiral = read_mesh(SCENES / "spiral_cfl.obj")
    p, n = floor_points()
    r = compute_irradiance(spiral, p, n, flux_lm=900.0, method="hemicube", tolerance=tol)
    assert_warned(r, tol)
    ref = compute_irradiance(spiral, p, n, flux_lm=900.0, method="focused", resolution=512).irradiance
    assert np.sqrt(np.mean((r.irradiance / ref - 1) ** 2)) <= r.error_estimate["rms"]


def test_cli_hemicube_far_from_a_small_lamp_warns_and_writes(tmp_path):
    """The same through the command line (solver.cli.main): exit 0, the outputs written, the
    warning in the summary's decisions (the command prints decisions['warnings'] on stderr)."""
    import json
    from solver.cli import main
    p, n = floor_points()
    rows = ["x,y,z,nx,ny,nz"] + [",".join(f"{v:g}" for v in (*a, *b)) for a, b in zip(p, n)]
    (tmp_path / "floor.csv").write_text("\n".join(rows) + "\n")
    rc = main(["irradiance", "--method", "hemicube", "--emitter", str(SCENES / "spiral_cfl.obj"), "--flux-lm", "900",
               "--receivers", str(tmp_path / "floor.csv"), "--out", str(tmp_path / "r.csv"), "--json",
               str(tmp_path / "s.json"), "--quiet", "--no-cache", "--workers", "1"])
    assert rc == 0 and (tmp_path / "r.csv").exists()
    doc = json.loads((tmp_path / "s.json").read_text())
    assert doc["resolution"] == HEMICUBE_LADDER[-1] and doc["error_estimate"]["rms"] > 0.005
    assert "not reached within the ladder" in doc["decisions"]["warnings"][0]


def test_small_cube_by_hemicube_over_the_desk_ends_at_the_top_of_its_ladder():
    """A closed 2 cm cube 0.5 m above the bundled desk points, --method hemicube at the default
    tolerance. The cube is convex, so analytic is exact: the reference. The estimate must be at
    least the true error (measured 1.02 % true, 1.35 % estimated)."""
    p, n = read_points_csv(SCENES / "desk_points.csv", "m")
    cube = box((-0.01, -0.01, -0.01), (0.01, 0.01, 0.01))
    r = compute_irradiance(cube, p, n, flux_lm=900.0, method="hemicube", tolerance=0.005)
    assert_warned(r, 0.005)
    exact = compute_irradiance(cube, p, n, flux_lm=900.0, method="analytic").irradiance
    assert np.sqrt(np.mean((r.irradiance / exact - 1) ** 2)) <= r.error_estimate["rms"]


@pytest.mark.slow
def test_scene_with_hemicube_method_warns_instead_of_failing():
    """A scene whose [solve] method is hemicube (the spiral over the same floor points): the direct
    stage resolves its settings once per lamp (radiosity calls resolve_accuracy), runs at the top
    of the ladder and reports the warning in the lamp's decisions."""
    from solver.core.scene import Grid, Scene, SceneObject, SolveSettings
    from solver.solves.radiosity import solve_scene
    p, n = floor_points()
    sc = Scene(objects=[SceneObject("Lamp", read_mesh(SCENES / "spiral_cfl.obj"), "emitter", flux_lm=900.0)],
               grids=[Grid("G", p, n)])
    r = solve_scene(sc, SolveSettings(method="hemicube", indirect=False, accuracy=0.005))
    d = r.decisions["emitters"]["Lamp"]
    assert "not reached within the ladder" in d["warnings"][0]
    assert np.isfinite(r.grids[0].e_direct).all() and r.error_estimate["rms"] > 0.005
