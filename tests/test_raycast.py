"""Ray casting (solver/formfactors/raycast.py) against brute force: every triangle tested.

The tree only chooses which triangles to test (padded boxes can add candidates, never drop one),
and the triangle test is the same Moller-Trumbore arithmetic, so the nearest triangle must be the
same one and its distance equal to rounding: 1e-12 relative. Rays that hit an edge or a vertex
shared by two triangles could pick either; random rays hit one with probability 0, and the
construction cases below count a hit on either triangle.
"""
from __future__ import annotations

import numpy as np
import pytest

from blend_scenes.make_optics_scenes import downlight_reflector
from solver.core.lamps import ballast_housing, merge_meshes, spiral_cfl
from solver.formfactors.raycast import brute_force, build_bvh, cast


@pytest.fixture(scope="module")
def scene():
    lamp = spiral_cfl(segments_per_turn=22, segments_around=8)
    top = float(lamp.vertices[:, 2].max())
    m = merge_meshes([lamp, ballast_housing(top), downlight_reflector(24)])
    return m.corners, build_bvh(m.corners)


def _rays(n, rng, spread=0.03):
    o = rng.normal(size=(n, 3)) * spread
    d = rng.normal(size=(n, 3))
    return o, d / np.linalg.norm(d, axis=1)[:, None]


def _same(a, b):
    np.testing.assert_array_equal(a.triangle, b.triangle)
    hit = b.triangle >= 0
    np.testing.assert_allclose(a.distance[hit], b.distance[hit], rtol=1e-12)
    assert np.isinf(a.distance[~hit]).all()
    np.testing.assert_allclose(a.u[hit], b.u[hit], atol=1e-9)
    np.testing.assert_allclose(a.v[hit], b.v[hit], atol=1e-9)


@pytest.mark.slow
def test_against_brute_force(scene):
    corners, bvh = scene
    rng = np.random.default_rng(3)
    o, d = _rays(1500, rng)
    _same(cast(bvh, o, d, t_min=0.0), brute_force(corners, o, d))
    # rays from outside toward the luminaire, parallel bundles (orthographic views)
    for direction in ([0.0, 0.0, 1.0], [0.3, -0.2, 1.0], [1.0, 0.0, 0.0], [0.2, 0.1, -1.0]):
        w = np.asarray(direction) / np.linalg.norm(direction)
        oo = rng.uniform(-0.16, 0.16, size=(800, 3)) - 0.5 * w
        dd = np.tile(w, (800, 1))
        _same(cast(bvh, oo, dd, t_min=0.0), brute_force(corners, oo, dd))


def test_hit_points_and_limits(scene):
    corners, bvh = scene
    rng = np.random.default_rng(4)
    o, d = _rays(1000, rng)
    h = cast(bvh, o, d)
    k = h.hit
    c = corners[h.triangle[k]]
    p = c[:, 0] + h.u[k, None] * (c[:, 1] - c[:, 0]) + h.v[k, None] * (c[:, 2] - c[:, 0])
    np.testing.assert_allclose(p, o[k] + h.distance[k, None] * d[k], atol=1e-12)
    # t_max: only hits nearer than it, the same nearest ones
    tmax = np.where(k, h.distance * 0.5, 1.0)
    hm = cast(bvh, o, d, t_max=tmax)
    _same(hm, brute_force(corners, o, d, t_max=tmax))
    assert not hm.hit[k].any()
    # skip: rays leaving a hit point ignore the triangle they leave (continuation rays)
    d2 = -d[k]
    hs = cast(bvh, p, d2, skip=h.triangle[k])
    _same(hs, brute_force(corners, p, d2, skip=h.triangle[k], t_min=1e-12 * bvh.size))
    assert (hs.triangle != h.triangle[k]).all()


def test_batches_and_pair_budget(scene):
    corners, bvh = scene
    rng = np.random.default_rng(5)
    o, d = _rays(700, rng)
    ref = cast(bvh, o, d)
    _same(cast(bvh, o, d, batch=64), ref)
    _same(cast(bvh, o, d, pair_budget=50), ref)  # every batch split down to a few rays


def test_axis_parallel_and_edges():
    # two triangles forming the unit square in z = 0, split along its diagonal
    c = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0]], [[0, 0, 0], [1, 1, 0], [0, 1, 0]]], float)
    bvh = build_bvh(c)
    o = np.array([[0.25, 0.1, 1.0], [0.5, 0.5, 1.0], [0.0, 0.5, 1.0], [2.0, 0.5, 1.0], [0.5, 0.5, -1.0],
                  [-1.0, 0.5, 0.0]])
    d = np.array([[0, 0, -1.0], [0, 0, -1.0], [0, 0, -1.0], [0, 0, -1.0], [0, 0, -1.0], [1.0, 0, 0]])
    h = cast(bvh, o, d)
    assert h.triangle[0] == 0 and abs(h.distance[0] - 1) < 1e-15
    assert h.triangle[1] in (0, 1) and abs(h.distance[1] - 1) < 1e-15  # on the shared diagonal
    assert h.triangle[2] == 1  # on the square's outer edge
    assert h.triangle[3] == -1 and h.triangle[4] == -1  # beside it; pointing away
    assert h.triangle[5] == -1  # in the plane of the triangles: det = 0, no hit
    one = build_bvh(c[:1])
    assert cast(one, o[:1], d[:1]).triangle[0] == 0
