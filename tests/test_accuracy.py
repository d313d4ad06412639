"""Accuracy the user asks for, on any lamp: open meshes closed by lids, the tolerance-driven choice of
method and resolution (solver/solves/accuracy.py) and its error estimate.

References are independent of the code under test: the same lamp closed by its own (dark) end caps
for the lids; converged high-resolution runs whose own convergence is measured in the test for the
tolerance (their change from the next resolution down must be below a tenth of the tolerance).
"""
import numpy as np
import pytest

import solver.solves.direct as direct
from solver.lamps import desk_grid_points, spiral_cfl, stick_lamp, tube_mesh
from solver.mesh import Mesh, cap_holes, edge_topology, boundary_loops, is_closed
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
    monkeypatch.setattr(direct, "CAP_HOLES", False)
    raw = compute_irradiance(opened, p, n, exitance_w_m2=1.0, method=method, resolution=res)
    assert (ref.irradiance > 0).all()
    # tolerance: the same pixels win in all three (lids and caps are the same triangles, back faces
    # never beat a front face); 1e-9 relative leaves room for summation order only
    assert np.abs(lid.irradiance / ref.irradiance - 1).max() < 1e-9
    assert np.abs(raw.irradiance / ref.irradiance - 1).max() < 1e-9
    assert "closed by 72 non-emitting lid triangles" in lid.decisions["emitter_holes"]
    assert raw.decisions["emitter_holes"].startswith("left open")
    assert lid.decisions["emitter_closed"] is False
