"""The independent path tracer (references/path_tracer.py) checked on its own: the bounding-box ray cast
against the brute force, and the estimator against a closed form and against itself with its
variance-reduction switched off (each variant is unbiased, so they agree within their standard
errors).

Tolerances: the box test only prunes triangles whose padded box a ray misses, and the Moller-
Trumbore arithmetic per (ray, triangle) is the same code on the same numbers, so t must agree
bit for bit; the triangle index may differ only at a tie (then the brute force's triangle gives
the same t). Monte Carlo comparisons: 4 combined standard errors (a false failure about once in
16,000 per comparison; the seeds are fixed, so a run is deterministic).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from references.path_tracer import Boxes, Scene, _intersect_all, _moller_trumbore, read_obj

OFFICE = Path(__file__).resolve().parents[2] / "blend_scenes" / "office"


def _box_corners(lo, hi, inward=True):
    """12 triangles of an axis-aligned box, facing inward (or outward)."""
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]])
    quads = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (2, 3, 7, 6), (1, 2, 6, 5), (0, 4, 7, 3)]  # outward
    f = [(a, b, c) for a, b, c, d in quads] + [(a, c, d) for a, b, c, d in quads]
    f = np.array(f)
    return v[f[:, ::-1]] if inward else v[f]


def _assert_same_hits(corners, orig, dirs):
    v0, e1, e2 = corners[:, 0], corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    tb, ib = _intersect_all(orig, dirs, v0, e1, e2)
    tf, i_f = Boxes(v0, e1, e2).intersect(orig, dirs)
    np.testing.assert_array_equal(tf, tb)
    assert np.all((ib >= 0) == (i_f >= 0))
    tie = np.nonzero(ib != i_f)[0]
    if len(tie):  # a tie: the other triangle gives the very same t
        k = i_f[tie]
        t_other = _moller_trumbore(orig[tie], dirs[tie], v0[k], e1[k], e2[k])
        np.testing.assert_array_equal(t_other, tb[tie])
    return tb, ib


def test_boxes_give_the_brute_force_hits_on_a_random_scene():
    rng = np.random.default_rng(5)
    centre = rng.random((400, 1, 3))
    corners = np.concatenate([centre + 0.08 * rng.normal(size=(400, 3, 3)), _box_corners((-0.2,) * 3, (1.2,) * 3)])
    n = 3000
    orig = rng.random((n, 3)) * 1.2 - 0.1  # inside the closing box
    dirs = rng.normal(size=(n, 3))
    axis = rng.random(n) < 0.2  # axis-aligned rays: zero direction components, flat boxes
    dirs[axis] = np.eye(3)[rng.integers(0, 3, axis.sum())] * rng.choice([-1, 1], (axis.sum(), 1))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    # rays leaving a triangle as the tracer casts them (origin on it, nudged along the direction)
    k = rng.integers(0, len(corners), 500)
    a, b = rng.random(500) * 0.5, rng.random(500) * 0.5
    orig[:500] = corners[k, 0] + a[:, None] * (corners[k, 1] - corners[k, 0]) + b[:, None] * (corners[k, 2] - corners[k, 0])
    orig[:500] += 1e-7 * dirs[:500]
    tb, ib = _assert_same_hits(corners, orig, dirs)
    assert (ib >= 0).mean() > 0.95  # the closing box: nearly every ray hits something


@pytest.mark.slow
def test_boxes_give_the_brute_force_hits_on_the_office_lamp():
    corners = np.concatenate([read_obj(OFFICE / "spiral_1.obj"), read_obj(OFFICE / "ballast_1.obj")])
    lo, hi = corners.min((0, 1)), corners.max((0, 1))
    mid, size = (lo + hi) / 2, (hi - lo).max()
    rng = np.random.default_rng(7)
    n = 2000
    u = rng.normal(size=(n, 3))
    orig = mid + 1.5 * size * u / np.linalg.norm(u, axis=1)[:, None]
    target = lo + rng.random((n, 3)) * (hi - lo)  # aim into the lamp's box
    dirs = target - orig
    # half the rays leave the lamp's own surface in a random front direction (its self-shadowing)
    k = rng.integers(0, len(corners), n // 2)
    orig[: n // 2] = corners[k].mean(1)
    nrm = np.cross(corners[k, 1] - corners[k, 0], corners[k, 2] - corners[k, 0])
    d = rng.normal(size=(n // 2, 3))
    d *= np.sign((d * nrm).sum(1))[:, None]
    dirs[: n // 2] = d
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    orig[: n // 2] += 1e-7 * dirs[: n // 2]
    tb, ib = _assert_same_hits(corners, orig, dirs)
    assert 0.3 < (ib >= 0).mean() < 0.99  # rays both hit and miss


def test_tmax_never_drops_a_hit_before_it():
    rng = np.random.default_rng(9)
    corners = rng.random((300, 1, 3)) + 0.1 * rng.normal(size=(300, 3, 3))
    v0, e1, e2 = corners[:, 0], corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    orig = rng.random((2000, 3))
    dirs = rng.normal(size=(2000, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    tb, ib = _intersect_all(orig, dirs, v0, e1, e2)
    reach = rng.random(2000) * 0.6
    tf, _ = Boxes(v0, e1, e2).intersect(orig, dirs, tmax=reach)
    before = tb < reach
    np.testing.assert_array_equal(tf[before], tb[before])
    assert np.all(tf[~before] >= reach[~before])


def _rect_factor(a, b, h):
    """Point to a parallel rectangle a x b at height h, the normal through a corner (Howell's
    catalogue, configuration B-3)."""
    x, y = a / h, b / h
    return (x / np.sqrt(1 + x * x) * np.arctan(y / np.sqrt(1 + x * x))
            + y / np.sqrt(1 + y * y) * np.arctan(x / np.sqrt(1 + y * y))) / (2 * np.pi)


def _lamp_and_plate():
    """A 1 x 1 m emitter facing down at z = 1 (exitance 1000) and a reflecting plate (rho 0.8)
    hanging from its edge x = 0.5 down to z = 0.5, facing -x: the plate touches the emitter, the
    case where the next-event estimate alone has an unbounded 1/d^2."""
    lamp = np.array([[[-0.5, -0.5, 1], [0.5, 0.5, 1], [0.5, -0.5, 1]], [[-0.5, -0.5, 1], [-0.5, 0.5, 1], [0.5, 0.5, 1]]])
    plate = np.array([[[0.5, -0.5, 0.5], [0.5, 0.5, 1], [0.5, 0.5, 0.5]], [[0.5, -0.5, 0.5], [0.5, -0.5, 1], [0.5, 0.5, 1]]])
    assert np.cross(lamp[:, 1] - lamp[:, 0], lamp[:, 2] - lamp[:, 0])[:, 2].max() < 0
    assert np.cross(plate[:, 1] - plate[:, 0], plate[:, 2] - plate[:, 0])[:, 0].max() < 0
    return Scene(np.concatenate([lamp, plate]), [0, 0, 0.8, 0.8], [1000.0, 1000.0, 0, 0])


@pytest.mark.slow
def test_direct_part_against_the_closed_form_and_mis_against_plain_next_event():
    sc = _lamp_and_plate()
    pts = np.array([[0.0, 0.0, 0.0], [-0.3, 0.2, 0.0], [0.2, -0.1, 0.3]])
    nrm = np.tile([0.0, 0.0, 1.0], (3, 1))
    exact = np.array([sum(_rect_factor(a, b, 1 - p[2]) for a in (0.5 - p[0], 0.5 + p[0])
                          for b in (0.5 - p[1], 0.5 + p[1])) for p in pts]) * 1000.0
    mis = sc.irradiance_stats(pts, nrm, paths=8000, seed=1)
    plain = sc.irradiance_stats(pts, nrm, paths=8000, seed=2, mis=False)
    for s in (mis, plain):
        assert np.all(np.abs(s["e_direct"] - exact) <= 4 * s["se_direct"]), (s["e_direct"], exact)
    assert np.all(mis["e_indirect"] > 0.02 * mis["e"])  # the plate's light is there
    assert np.all(np.abs(mis["e_indirect"] - plain["e_indirect"])
                  <= 4 * np.hypot(mis["se_indirect"], plain["se_indirect"]))


@pytest.mark.slow
def test_russian_roulette_changes_nothing_but_the_noise():
    """A closed box (rho 0.7, so paths bounce ~3 times) with a small ceiling emitter: roulette
    after 1 bounce against none within the first 30 bounces (0.7^30 = 2e-5 of the light left
    beyond)."""
    room = _box_corners((0, 0, 0), (2, 2, 2))
    lamp = np.array([[[0.8, 0.8, 1.99], [1.2, 1.2, 1.99], [1.2, 0.8, 1.99]],
                     [[0.8, 0.8, 1.99], [0.8, 1.2, 1.99], [1.2, 1.2, 1.99]]])
    sc = Scene(np.concatenate([room, lamp]), [0.7] * 12 + [0, 0], [0] * 12 + [500.0, 500.0])
    pts = np.array([[1.0, 1.0, 0.5], [0.3, 1.5, 1.0]])
    nrm = np.array([[0, 0, 1.0], [1.0, 0, 0]])
    rr = sc.irradiance_stats(pts, nrm, paths=2000, seed=3, min_bounces=1)
    full = sc.irradiance_stats(pts, nrm, paths=2000, seed=4, min_bounces=30, max_bounces=30)
    assert np.all(rr["e_indirect"] > 0.3 * rr["e"])  # interreflection matters
    assert np.all(np.abs(rr["e_indirect"] - full["e_indirect"]) <= 4 * np.hypot(rr["se_indirect"], full["se_indirect"]))


@pytest.mark.parametrize("accelerate", [True, False])
def test_the_old_api_and_the_boxes_give_the_same_numbers(accelerate):
    """Scene.irradiance keeps its 4-tuple; with and without boxes the same random numbers give the
    same estimates (the hits are the same)."""
    sc = _lamp_and_plate()
    sc_b = Scene(sc.c, sc.rho, sc.m, accelerate=accelerate)
    pts, nrm = np.array([[0.1, 0.1, 0.0]]), np.array([[0, 0, 1.0]])
    e, se, ed, ei = sc.irradiance(pts, nrm, paths=500, seed=8)
    e2, se2, ed2, ei2 = sc_b.irradiance(pts, nrm, paths=500, seed=8)
    np.testing.assert_allclose([e, se, ed, ei], [e2, se2, ed2, ei2], rtol=1e-12)
    np.testing.assert_allclose(e, ed + ei, rtol=1e-12)


def _lamp_under_ballast(guide):
    """A 10 x 10 x 15 cm emitting box (open at the top, exitance 1000) under a reflecting 12 x 12 x
    5 cm box (rho 0.5) that it touches, in a closed room (rho 0.6): the office's lamp and ballast."""
    lamp = _box_corners((-0.05, -0.05, 0.8), (0.05, 0.05, 0.95), inward=False)
    lamp = lamp[lamp[:, :, 2].mean(1) < 0.9499]
    ballast = _box_corners((-0.06, -0.06, 0.95), (0.06, 0.06, 1.0), inward=False)
    room = _box_corners((-1, -1, -0.5), (1, 1, 1.4))
    k = len(lamp)
    return Scene(np.concatenate([lamp, ballast, room]), [0] * k + [0.5] * 12 + [0.6] * 12, [1000.0] * k + [0] * 24,
                 guide=[np.arange(k, k + 12)] if guide else None)


@pytest.mark.slow
def test_bounces_aimed_at_a_bright_reflector_keep_the_expectation():
    """Every bounce aiming at the ballast with probability 0.25 (the weights of the next-event
    estimates then use the mixture's density): the same E as plain cosine bounces within 4
    combined standard errors. (The next-event weight left on the cosine density at the later
    vertices made E_indirect 7 % high here, 5 standard errors.)"""
    pts, nrm = np.array([[0.0, 0.0, 0.0], [0.4, 0.2, 0.0]]), np.tile([0.0, 0.0, 1.0], (2, 1))
    g = _lamp_under_ballast(True).irradiance_stats(pts, nrm, paths=25000, seed=11)
    c = _lamp_under_ballast(False).irradiance_stats(pts, nrm, paths=25000, seed=12)
    for part, se in (("e_indirect", "se_indirect"), ("e_direct", "se_direct")):
        assert np.all(np.abs(g[part] - c[part]) <= 4 * np.hypot(g[se], c[se])), (part, g[part], c[part])
    assert np.all(c["e_indirect"] > 0.5 * c["e_direct"])
