"""The rasteriser's fast paths (raster.py, views.py): float32 for the focused view of a closed lamp,
the top-left fill rule on antisymmetric edge functions, and the focused view's turned pixel grid.

References: the same rasteriser in float64 (single precision must only move pixel centres within
rounding of an edge), an undivided square (a subdivided one must cover the same pixel centres:
no crack, no pixel counted twice), and a converged focused run (focused 256) for the turned grid.
"""
from __future__ import annotations

import numpy as np
import pytest

import solver
from solver.formfactors import views
from solver.core.lamps import ZOO, desk_grid_points
from solver.formfactors.context import build_context
from solver.solves.direct import compute_irradiance


def _ff(mesh, p, n, res, **kw):
    return compute_irradiance(mesh, p, n, exitance_w_m2=1.0, method="focused", resolution=res, **kw)


def test_single_precision_matches_double(monkeypatch):
    """float32 (the default for a closed lamp's focused view) against float64 on the same pixels.
    Tolerance: float32 moves an edge by < 1e-3 pixel, so a receiver loses or gains a pixel centre
    only where one lies that close to the lamp's silhouette; one pixel of the ~1000 the lamp covers
    at N = 48 is 1e-3 of F: <= 2e-3 per receiver, <= 3e-4 RMS over them (measured: 7e-4 / 5e-5 on
    the zoo)."""
    lamp = ZOO["spiral_4t_p20_coarse"]()
    p, n = desk_grid_points(nx=6, ny=6)
    ctx = build_context(lamp)
    assert views._single("focused", "focused", 48, ctx)
    single = _ff(lamp, p, n, 48, keep_matrix=True)
    monkeypatch.setattr(views, "_single", lambda *a: False)
    double = _ff(lamp, p, n, 48, keep_matrix=True)
    d = single.form_factor / double.form_factor - 1
    assert np.abs(d).max() <= 2e-3 and np.sqrt(np.mean(d * d)) <= 3e-4, (np.abs(d).max(), np.sqrt(np.mean(d * d)))
    # the per-triangle split too: only pixels near an edge change hands
    assert np.abs(single.matrix - double.matrix).sum() <= 4e-3 * double.form_factor.sum()


@pytest.mark.parametrize("single", [True, False])
def test_subdivided_square_covers_the_same_pixels(monkeypatch, single):
    """A 0.2 m square 1 m above the receiver, turned by an irrational angle, as 2 triangles and as
    a 40 x 40 grid of 3200 (cells of 1.6 pixels, so every small box class is used): the focused view (7 sphere radii away) must win the same pixel centres with
    both, so F agrees to rounding (1e-12): the edge functions of a shared edge are exact negatives,
    and the top-left rule gives a centre on an edge or a vertex to exactly one triangle. A crack
    or a double count would move F by one pixel, 1/3000 at N = 64."""
    if not single:
        monkeypatch.setattr(views, "_single", lambda *a: False)
    k, a = 40, 0.2
    g = np.linspace(-a / 2, a / 2, k + 1)
    x, y = np.meshgrid(g, g)
    c, s = np.cos(0.37), np.sin(0.37)
    v = np.column_stack([c * x.ravel() - s * y.ravel() + 0.013, s * x.ravel() + c * y.ravel() - 0.021,
                         np.full(x.size, 1.0)])
    i = np.arange(k * k).reshape(k, k) + np.arange(k)[:, None]  # lower-left corner of each cell
    quads = np.stack([i, i + 1, i + k + 2, i + k + 1], -1).reshape(-1, 4)
    tri = np.concatenate([quads[:, [0, 2, 1]], quads[:, [0, 3, 2]]])  # facing down, to the receiver
    corners = [0, k, (k + 1) * (k + 1) - 1, k * (k + 1)]
    big = np.array([[corners[0], corners[2], corners[1]], [corners[0], corners[3], corners[2]]])
    p, n = np.array([[0.0, 0.0, 0.0], [0.05, -0.03, 0.0]]), np.array([[0, 0, 1.0], [0, 0.1, 1.0]])
    fine = solver.mesh_from_arrays(v, tri, name="fine")[0]
    coarse = solver.mesh_from_arrays(v, big, name="coarse")[0]
    f1, f2 = _ff(fine, p, n, 64).form_factor, _ff(coarse, p, n, 64).form_factor
    assert np.abs(f1 / f2 - 1).max() < 1e-12, f1 / f2 - 1


@pytest.mark.slow
def test_turned_focused_grid_on_a_lying_stick():
    """The lying 3U stick seen from the desk: its legs are straight edges along world axes. With the
    focused image tied to the world axes they fell along pixel rows and every edge pixel erred alike
    (focused 48: 1.26 % RMS against focused 384); turned by atan(1 / golden ratio) the errors average
    out (0.24 %). Tolerance 0.5 %: half the default tolerance, between the two."""
    lamp = ZOO["stick_3u_side"]()
    p, n = desk_grid_points(nx=7, ny=7)
    ref = _ff(lamp, p, n, 256).form_factor
    got = _ff(lamp, p, n, 48).form_factor
    err = np.sqrt(np.mean((got / ref - 1) ** 2))
    assert err < 0.005, err


def test_pairs_all_clipped_at_the_near_plane():
    """Every candidate triangle lies nearer than the near plane: no pair is left to sort (the
    office's direct stage met this: a receiver whose only candidates were clipped). Reference: no
    pixel covered, zero weights, no exception."""
    from solver.formfactors.raster import Views, rasterize
    v = Views(origin=np.zeros((1, 3)), basis=np.eye(3)[None], x0=np.array([-1.0]), y0=np.array([-1.0]),
              dx=np.array([0.25]), dy=np.array([0.25]), nx=np.array([8]), ny=np.array([8]))
    qv = np.array([[[-0.5, -0.5, 1e-3], [0.5, -0.5, 1e-3], [0.0, 0.5, 1e-3]]])  # w = 1e-3 < near 1e-2
    stats = rasterize(v, qv, np.array([[0, 1, 2]]), np.array([0]), np.array([0]),
                      lambda view, ix, iy: np.ones(len(ix)), 1e-2)
    assert stats.win_weight.sum() == 0 and stats.in_count.sum() == 0


@pytest.mark.parametrize("method, res", [("hemicube", 64), ("focused", 48), ("hybrid", 32)])
def test_zbuffer_groups_change_no_value(monkeypatch, method, res):
    """The views of a chunk are rasterised in groups whose pixels fit ZBUF_BUDGET (a 2 cm cube in
    256 hemicubes of 2048 once asked for a 24 GB z-buffer). Which group a view falls in must change
    no value: every view gets its own group at a budget of one pixel, one group for the chunk at the
    default; the reference is the default run, and the results must be identical (each pair's
    pixels and their order within it do not depend on the grouping)."""
    from solver.core.lamps import box
    from solver.formfactors import raster
    cube = box((-0.01, -0.01, -0.01), (0.01, 0.01, 0.01))
    lamp = ZOO["spiral_4t_p20_coarse"]()
    p, n = desk_grid_points(nx=5, ny=4)
    ref = [compute_irradiance(m, p, n, exitance_w_m2=1.0, method=method, resolution=res, keep_matrix=True).matrix
           for m in (cube, lamp)]
    monkeypatch.setattr(raster, "ZBUF_BUDGET", 1)
    got = [compute_irradiance(m, p, n, exitance_w_m2=1.0, method=method, resolution=res, keep_matrix=True).matrix
           for m in (cube, lamp)]
    for a, b in zip(ref, got):
        np.testing.assert_array_equal(a, b)
