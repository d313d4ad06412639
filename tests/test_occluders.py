"""Occluders block at every distance between the receiver and the lamp, in every method (issue 13).

Scene (local frame, then turned by THETA about z so that no edge is parallel to a pixel row):
receivers on the plane z = 0, normals +z; the lamp a flat S x S square (2 x 2 quads) at height H
facing down, centred over the origin; one occluder at height h, from 1 mm above the receivers to
1 mm below the lamp, for two lamp heights: H = 0.5 m (the focused view) and H = 0.05 m (receivers
within FOCUS_MIN_DISTANCE lamp radii: focused and hybrid fall back to the hemicube). Occluders:

- plate: a rectangle at z = h;
- box: a closed box z in [h - d, h + d], d = min(h, H - h) / 2 (so it stays between the two);
- sliver: a strip 0.6 m long whose width is 0.015-0.08 h / H (aspect ratio up to 5000 at 1 mm).

Each comes in three placements. From a receiver (0, y, 0) a ray to the lamp point (X, Y, H) passes
height z at x = X z / H, so an occluder edge at x = e z / H casts the shadow edge X = e on the lamp
(the box's nearest silhouette is its top edge, at z = h + d):
- full: the occluder covers the whole cone to the lamp: every method must give exactly 0;
- outside: its edge at 1.05 times the cone's half-width at its height (S / 2 z / H): it is in no
  ray's way, so every method must give bit for bit the value without it (auto: focused at its
  default resolution, what auto picks once an occluder is present); likewise an occluder entirely
  below the receivers' horizon and one behind the lamp;
- partial: the plate and the box hide X >= 0.01, the sliver the band -0.01 <= X <= 0.005.

References for the partial shadow:
- the ray-traced quadrature of references/brute_force.py (visibility rays from the receiver to every
  quadrature node, blocked by the occluder's triangles; refine_levels=6:
  measured 1.6e-3 relative at worst, 0.37 of its own error estimate, which the tolerance adds), itself checked against
  the closed form of the visible rectangles (Modest #10 by superposition) to 3x its stated error;
- hemicube and paper (and focused's hemicube fallback): the same rule evaluated independently, a
  ray (brute_force.emitter_seen) through the centre of every top-face pixel near the lamp, weighted
  by the pixel's exact delta form factor (Modest #10 over the pixel) or 1 / (3 N^2). The rasteriser
  tests pixel centres too, so the two agree exactly unless a centre lies within rounding of an
  edge; tolerance one pixel's weight (measured: 0).
- focused and hybrid against the quadrature within the aliasing bound of the visible region's
  outline (the rule of tests/test_properties.py and tests/test_form_factors.py): P outline pixels,
  P <= sqrt(2) L + 2 per edge with L the outline length in pixels (the lamp's perimeter 4 S plus at
  most two shadow edges of length S across it), each pixel's weight at most its area / pi; in
  random phase the errors cancel, sigma = sqrt(P / 12) w_max, tolerance 4 sigma plus 3x the
  reference's error. Focused pixel: the window spans at most sqrt(2) S / (H - 0) in plane units
  (the bounding box of the turned square), over n pixels; hemicube pixel: 2 / N.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from references import brute_force as bf
from references import closed_forms as cf
import solver

S = 0.05
THETA = 0.4
LAMP_HEIGHTS = (0.5, 0.05)
METHODS = (("auto", None), ("focused", 48), ("hybrid", 64), ("hemicube", 128), ("paper", 128))
SHAPES = ("plate", "box", "sliver")
FULL_RX = np.array([[0, 0, 0], [0, 0.05, 0], [0, -0.08, 0.0]])  # x = 0: inside every full shadow
PART_RX = np.array([[0, 0, 0], [0, 0.01, 0.0]])  # the lamp in the top face also at H = 0.05
UP = np.array([0, 0, 1.0])
TURN = np.array([[np.cos(THETA), -np.sin(THETA), 0], [np.sin(THETA), np.cos(THETA), 0], [0, 0, 1]])


def heights(H):
    """1 mm above the receivers to 1 mm below the lamp."""
    return (0.001, 0.02 * H, 0.2 * H, 0.5 * H, 0.8 * H, H - 0.001) if H > 0.1 else \
        (0.001, 0.2 * H, 0.5 * H, 0.8 * H, H - 0.001)


def lamp_arrays(H):
    return cf.rectangle_mesh([-S / 2, -S / 2, H], [S, 0, 0], [0, S, 0], [0, 0, 0], 2, 2)


def box_arrays(x0, x1, y0, y1, z0, z1):
    v = np.array([[x, y, z] for z in (z0, z1) for y in (y0, y1) for x in (x0, x1)], float)
    quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    return v, np.array([[q[0], q[1], q[2]] for q in quads] + [[q[0], q[2], q[3]] for q in quads])


def strip_arrays(x0, x1, y0, y1, z):
    return np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]]), np.array([[0, 1, 2], [0, 2, 3]])


def occluder_arrays(shape, placement, h, H):
    """(V, T) in the local frame; see the module docstring."""
    c = S / 2 / H  # the cone's half-width per unit height (receivers on x = 0)
    if shape == "box":
        d = min(h, H - h) / 2
        z = h + d  # the top edge is the nearest silhouette
        e = {"full": -0.15, "partial": 0.01 * z / H, "outside": 1.05 * c * z}[placement]
        return box_arrays(e, 0.15 if placement == "full" else e + 0.3, -0.15, 0.15, h - d, h + d)
    if shape == "plate":
        e = {"full": -0.3, "partial": 0.01 * h / H, "outside": 1.05 * c * h}[placement]
        return strip_arrays(e, 0.3 if placement == "full" else e + 0.6, -0.3, 0.3, h)
    x0, x1 = {"full": (-0.04, 0.04), "partial": (-0.01, 0.005),
              "outside": (1.05 * c * H, 1.05 * c * H + 0.015)}[placement]
    return strip_arrays(x0 * h / H, x1 * h / H, -0.3, 0.3, h)


def turned(v):
    return np.asarray(v, float) @ TURN.T


def mesh(v, t, name):
    return solver.mesh_from_arrays(turned(v), np.asarray(t), name=name)[0]


def ff(H, occluder, points, method, n):
    r = solver.compute_irradiance(mesh(*lamp_arrays(H), "lamp"), turned(points), np.tile(UP, (len(points), 1)),
                                  exitance_w_m2=1.0, method=method, resolution=n,
                                  occluders=[occluder] if occluder is not None else [], keep_matrix=True)
    assert np.isfinite(r.matrix).all() and (r.matrix >= 0).all()
    return r


def unoccluded(H, points, method, n):
    """Without the occluder; auto there would be analytic, so compare with what it picks with one."""
    return ff(H, None, points, "focused" if method == "auto" else method, n)


@pytest.mark.slow
@pytest.mark.parametrize("H", LAMP_HEIGHTS)
@pytest.mark.parametrize("method,n", METHODS)
@pytest.mark.parametrize("shape", SHAPES)
def test_full_shadow_is_exactly_zero(shape, method, n, H):
    assert (unoccluded(H, FULL_RX, method, n).irradiance > 0).all()
    for h in heights(H):
        occ = mesh(*occluder_arrays(shape, "full", h, H), "occluder")
        got = ff(H, occ, FULL_RX, method, n).irradiance
        assert (got == 0).all(), (shape, method, H, h, got)


def _not_in_the_way(shape, h, H):
    yield "outside", mesh(*occluder_arrays(shape, "outside", h, H), "occluder")
    v, t = occluder_arrays(shape, "full", h, H)
    yield "below the horizon", mesh(v - [0, 0, v[:, 2].max() + 0.002], t, "occluder")
    yield "behind the lamp", mesh(v + [0, 0, H - v[:, 2].min() + 0.001], t, "occluder")


@pytest.mark.slow
@pytest.mark.parametrize("H", LAMP_HEIGHTS)
@pytest.mark.parametrize("method,n", METHODS)
@pytest.mark.parametrize("shape", SHAPES)
def test_unchanged_outside_the_shadow(shape, method, n, H):
    """Bit for bit: the occluder adds pixels the lamp does not win anyway."""
    free = unoccluded(H, PART_RX, method, n).matrix
    for h in heights(H):
        for where, occ in _not_in_the_way(shape, h, H):
            got = ff(H, occ, PART_RX, method, n).matrix
            np.testing.assert_array_equal(got, free, err_msg=f"{shape} {where} at h={h} ({method})")


def visible_rectangles(shape, y):
    """The lamp's unshadowed part seen from (0, y, 0), as rectangles in the local frame."""
    x = [(-S / 2, 0.01)] if shape in ("plate", "box") else [(-S / 2, -0.01), (0.005, S / 2)]
    return [(a, b, -S / 2 - y, S / 2 - y) for a, b in x]


@lru_cache(maxsize=None)
def quadrature(shape, h, H, i):
    """brute_force's ray-traced quadrature with the occluder, for receiver PART_RX[i]."""
    (lv, lt), (ov, ot) = lamp_arrays(H), occluder_arrays(shape, "partial", h, H)
    v, t, part = cf.merge_meshes((turned(lv), lt), (turned(ov), ot))
    return bf.form_factor_quadrature_mesh(turned(PART_RX[i:i + 1])[0], UP, v, t, part == 0, refine_levels=6)


def pixel_reference(shape, h, H, i, N, paper):
    """The hemicube rule by ray casting: rays through the top-face pixel centres (x, y, 1) around
    the lamp's image; the face's pixel lattice and weights are symmetric under the quarter turns,
    so world x, y axes give the same set as the solver's tangent frame for the normal +z."""
    (lv, lt), (ov, ot) = lamp_arrays(H), occluder_arrays(shape, "partial", h, H)
    v, t, part = cf.merge_meshes((turned(lv), lt), (turned(ov), ot))
    p = turned(PART_RX[i:i + 1])[0]
    img = v[t[part == 0].ravel()] - p
    img = img[:, :2] / img[:, 2:]
    lo = np.floor((img.min(0) + 1) * N / 2).astype(int) - 2
    hi = np.ceil((img.max(0) + 1) * N / 2).astype(int) + 2
    assert (lo >= 0).all() and (hi <= N).all()  # the lamp is inside the top face
    ix, iy = np.meshgrid(np.arange(lo[0], hi[0]), np.arange(lo[1], hi[1]), indexing="ij")
    x0, y0 = -1 + ix.ravel() * 2.0 / N, -1 + iy.ravel() * 2.0 / N
    d = np.column_stack([x0 + 1.0 / N, y0 + 1.0 / N, np.ones(len(x0))])
    seen = bf.emitter_seen(p, d, v, t, part == 0)
    if paper:
        return seen.sum() / (3.0 * N * N), 1.0 / (3.0 * N * N)
    w = cf.element_to_parallel_rectangle_offset(x0, x0 + 2.0 / N, y0, y0 + 2.0 / N, 1.0)
    return float(w[seen].sum()), float(w.max())


def aliasing_tol(view, n, H):
    """4 sigma of the outline error (module docstring), absolute."""
    pixel = np.sqrt(2) * S / H / n if view == "focused" else 2.0 / n
    outline = (4 * S + 2 * np.sqrt(2) * S) / H / pixel
    p = np.sqrt(2) * outline + 2 * 8
    return 4 * np.sqrt(p / 12) * pixel ** 2 / np.pi


@pytest.mark.slow
@pytest.mark.parametrize("H", LAMP_HEIGHTS)
@pytest.mark.parametrize("shape", SHAPES)
def test_reference_quadrature_matches_the_closed_form(shape, H):
    for h in heights(H):
        for i, (_, y, _) in enumerate(PART_RX):
            q = quadrature(shape, h, H, i)
            exact = sum(float(cf.element_to_parallel_rectangle_offset(*r, H)) for r in visible_rectangles(shape, y))
            assert abs(q.value - exact) <= 3 * q.stderr + 1e-12, (shape, h, H, q, exact)


@pytest.mark.parametrize("H", LAMP_HEIGHTS)
@pytest.mark.parametrize("method,n", METHODS)
@pytest.mark.parametrize("shape", SHAPES)
def test_partial_shadow(shape, method, n, H):
    from solver.core.constants import DEFAULT_RESOLUTION
    from solver.solves.direct import fallback_resolution
    n_used = n or DEFAULT_RESOLUTION["focused"]
    near = H < 0.1  # receivers within FOCUS_MIN_DISTANCE radii: focused and hybrid use the hemicube
    free = unoccluded(H, PART_RX, method, n).irradiance
    for h in heights(H):
        occ = mesh(*occluder_arrays(shape, "partial", h, H), "occluder")
        got = ff(H, occ, PART_RX, method, n).irradiance
        assert (got < 0.9 * free).all()  # the shadow hides 30 % of the lamp
        for i in range(len(PART_RX)):
            what = (shape, method, H, h, i)
            if method in ("hemicube", "paper") or (near and method in ("focused", "auto")):
                res = n_used if method in ("hemicube", "paper") else fallback_resolution(n_used)
                ref, pix = pixel_reference(shape, h, H, i, res, method == "paper")
                assert abs(got[i] - ref) <= pix, (what, got[i], ref)
            else:
                q = quadrature(shape, h, H, i)
                if near:  # hybrid's hemicube fallback
                    tol = aliasing_tol("hemicube", fallback_resolution(n_used), H)
                else:
                    tol = aliasing_tol("focused", n_used, H)
                assert abs(got[i] - q.value) <= tol + 3 * q.stderr, (what, got[i], q.value, tol)


SPIRAL_PLATE_HEIGHTS = (0.02, 0.3, 0.9, 1.5, 2.1)


@pytest.fixture(scope="module")
def spiral():
    from solver.core.lamps import spiral_cfl
    return spiral_cfl()


@pytest.mark.slow
@pytest.mark.parametrize("method", ("auto", "focused", "hybrid", "hemicube"))
def test_issue_13_spiral_over_a_floor_with_a_plate(spiral, method):
    """The issue's scene: the spiral 2.3 m above floor points, an opaque 0.6 x 0.6 m plate at
    0.02-2.1 m above the floor. Points whose whole cone to the lamp's bounding sphere passes through
    the plate (checked here) are dark in every method; points beside it keep the unoccluded value."""
    from solver.core.mesh import bounding_sphere
    c, r = bounding_sphere(spiral.vertices)
    floor = c[2] - 2.3
    under = np.array([[c[0] + dx, c[1] + dy, floor] for dx, dy in [(0, 0), (0.1, -0.05), (-0.08, 0.1)]])
    beside = np.array([[c[0] + 1.2, c[1], floor], [c[0], c[1] - 1.5, floor], [c[0] + 6, c[1], floor]])
    nrm = np.tile(UP, (3, 1))
    free = solver.compute_irradiance(spiral, beside, nrm, flux_lm=900.0, method="focused" if method == "auto"
                                     else method).irradiance
    for z in SPIRAL_PLATE_HEIGHTS:
        hz = floor + z
        plate = solver.mesh_from_arrays(np.array([[c[0] + x, c[1] + y, hz] for x, y in
                                                  [(-.3, -.3), (.3, -.3), (.3, .3), (-.3, .3)]]),
                                        np.array([[0, 1, 2], [0, 2, 3]]), name="plate")[0]
        # the cone from each point to the bounding sphere, at the plate's height, fits in the plate
        t = (hz - floor) / (c[2] - floor)
        cone = r * t / np.sqrt(1 - (r / 2.3) ** 2) * 1.01
        assert (np.abs(under[:, :2] - c[:2]) * (1 - t) + cone < 0.3).all()
        dark = solver.compute_irradiance(spiral, under, nrm, flux_lm=900.0, method=method, occluders=[plate])
        assert (dark.irradiance == 0).all(), (method, z, dark.irradiance)
        # beside: the cone misses the plate (its near side is beyond the plate's edge in x or y)
        off = (np.abs(beside[:, :2] - c[:2]) * (1 - t) - cone > 0.3).any(1)
        assert off.any()
        lit = solver.compute_irradiance(spiral, beside, nrm, flux_lm=900.0, method=method, occluders=[plate])
        np.testing.assert_array_equal(lit.irradiance[off], free[off], err_msg=f"{method} plate at {z} m")


@pytest.mark.slow
@pytest.mark.parametrize("method", ("hybrid", "focused", "hemicube"))
def test_receiver_inside_a_closed_box_near_the_spiral(spiral, method):
    """Receivers 1.2-1.95 lamp radii from the spiral's centre (so focused and hybrid use their hemicube)
    with random normals, each inside a closed 0.4 mm box: F = 0 exactly. Regression for hybrid:
    a lamp triangle too small to cover a pixel centre whose centroid is below the horizon is in no
    hemicube face, and its visibility defaulted to 1 whatever hid it (up to 0.3 % of the unoccluded
    F leaked through the box at these points); it is now a ray test against the occluders."""
    from solver.core.mesh import bounding_sphere
    c, r = bounding_sphere(spiral.vertices)
    rng = np.random.default_rng(1)
    pts = c + rng.normal(size=(40, 3)) * r * 0.9
    dist = np.linalg.norm(pts - c, axis=1) / r
    pts = pts[(dist > 1.2) & (dist < 1.95)]
    nrm = rng.normal(size=(len(pts), 3))
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    for p, n in zip(pts, nrm):
        d = 2e-4
        box = solver.mesh_from_arrays(*box_arrays(*(p[0] - d, p[0] + d), *(p[1] - d, p[1] + d),
                                                  *(p[2] - d, p[2] + d)), name="box")[0]
        r_ = solver.compute_irradiance(spiral, p[None], n[None], exitance_w_m2=1.0, method=method,
                                       occluders=[box])
        assert method == "hemicube" or r_.decisions["hemicube_receivers"] == 1
        assert r_.irradiance[0] == 0, (method, p, n, r_.irradiance)


@pytest.mark.parametrize("method,n", METHODS)
def test_receivers_at_the_foot_of_an_occluding_wall(method, n):
    """Floor points on the plane of an occluding wall 0.2 m beside the lamp (H = 0.5 m), the wall
    from the floor to 0.3 m above the lamp: on its plane up to rounding (the scene turned by THETA,
    so the rounding is not zero) a receiver is edge-on to the wall, which hides nothing: the
    unoccluded value bit for bit (the focused near plane once followed such a wall down to w ~
    1e-16 and its projection was noise: 0 to 0.54 of the light); 1e-9 m on the lamp's side the same;
    1e-6 m behind it (the lamp beyond the wall): 0."""
    H, xw = 0.5, 0.2
    wall = mesh(np.array([[xw, -1, 0], [xw, 1, 0], [xw, 1, H + 0.3], [xw, -1, H + 0.3]]),
                [[0, 1, 2], [0, 2, 3]], "wall")
    ys = np.array([-0.3, -0.05, 0.0, 0.12, 0.4])
    for dx, expect in ((0.0, "free"), (-1e-9, "free"), (1e-6, "dark")):
        pts = np.column_stack([np.full(len(ys), xw + dx), ys, np.zeros(len(ys))])
        got = ff(H, wall, pts, method, n).matrix
        if expect == "free":
            np.testing.assert_array_equal(got, unoccluded(H, pts, method, n).matrix, err_msg=f"{method} dx={dx}")
        else:
            assert (got == 0).all(), (method, got.sum(1))
