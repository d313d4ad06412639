"""Property-based tests (hypothesis) of the form-factor invariants on random scenes.

Every property runs on a fixed, bounded set of examples (derandomize=True: the same scenes on every
run and in CI, no example database needed) with deadline=None (the rasterising methods take tens
of milliseconds per scene, more on a loaded machine).

Invariants and their tolerances:
- bounds: every form factor F_ij >= 0, and sum_j F_ij <= 1 (+1e-12 rounding) for the methods that
  see occlusion (hemicube, focused, paper, hybrid); for analytic (no occlusion) only per triangle,
  and for the sum when the emitter is one planar convex polygon (it cannot overlap itself).
- reciprocity A_i F_ij = A_j F_ji between two random parallelograms, each finite factor the area
  mean of the point factors over a 12 x 12 Gauss-Legendre grid. Scenes are drawn so that each patch
  is wholly in front of the other's plane (no horizon clipping): the point factor is then analytic
  in the receiver position and Gauss-Legendre converges spectrally (measured residual < 1e-10 at
  this order and these separations); analytic must meet 1e-8, the hemicube (N = 128) twice the sum
  of the two directions' aliasing bounds B.
- invariance under translating the whole scene (rounding only: 1e-9 relative, 1e-13 absolute), under
  rotating it (analytic: 1e-9; the projections: exactly, to rounding, for the 24 rotations of the
  cube, which map the hemicube's axis-picked tangent frame onto itself; for a general rotation the
  pixel grid moves relative to the scene, so only within twice the aliasing bound).
- scaling every length by s with the same flux scales E by 1/s^2 (1e-9 relative: rounding only, the
  near plane and every tolerance in the solver are relative to the lamp size).
- the hemicube's error falls with resolution: at each N it is within the outline bound D(N) below,
  and D falls as 1/N.

Two error bounds for a projected method, both measured on the emitter's projection onto the plane at
unit height (the hemicube's top face, 2 x 2 units, N x N pixels):
- the outline bound D (deterministic, any orientation): only pixels that the emitter's outline
  crosses can be wrong, each by at most its own weight. An edge L pixels long crosses at most
  sqrt(2) L + 2 pixels, so |error| <= w_max * sum over edges (sqrt(2) L_e + 2), w_max the largest
  top-face pixel weight. It is what an outline parallel to the pixel rows can reach: all its pixels
  then err by the same fraction, so that error falls only as 1/N and can stay flat over several
  doublings of N (hypothesis finds such axis-aligned quads first).
- the aliasing bound B (statistical, tests/test_form_factors.py): when the outline's pixel phases
  are random the errors cancel, sigma = sqrt(P / 12) / A for A covered and P outline pixels; 4 sigma.
  Used for the reciprocity test, whose Gauss-Legendre mean over 144 receivers averages the phases.
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import solver
from solver.formfactors.analytic import point_triangle_form_factors

SETTINGS = dict(deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow,
                                                                         HealthCheck.filter_too_much])
PROJECTED = ("hemicube", "focused", "paper", "hybrid")
RES = 64

finite = st.floats(allow_nan=False, allow_infinity=False)


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@st.composite
def vectors(draw, lo=-1.0, hi=1.0):
    return np.array([draw(st.floats(lo, hi)) for _ in range(3)])


@st.composite
def directions(draw):
    v = draw(vectors())
    assume(np.linalg.norm(v) > 0.2)
    return unit(v)


@st.composite
def rotations(draw):
    """A uniformly parametrised proper rotation (unit quaternion from 4 normal-ish coordinates)."""
    q = np.array([draw(st.floats(-1, 1)) for _ in range(4)])
    assume(np.linalg.norm(q) > 0.2)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _cube_rotations():
    out = []
    for perm in ([0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]):
        for signs in np.ndindex(2, 2, 2):
            m = np.zeros((3, 3))
            m[np.arange(3), perm] = np.where(np.array(signs) == 1, -1.0, 1.0)
            if np.linalg.det(m) > 0:
                out.append(m)
    return out


CUBE_ROTATIONS = _cube_rotations()
assert len(CUBE_ROTATIONS) == 24


# Hypothesis favours simple numbers (0, 1, 1/3, and constants it collects from the loaded modules, so
# the examples depend on which test files are collected). From a receiver at such a point a silhouette
# edge can pass exactly through pixel centres (a vertical edge seen at a 1:3 ratio, say), where the
# rounding of a translation legitimately flips whole pixels. The receivers are therefore moved off
# the lattice of simple numbers by a fixed irrational offset: the invariances below are then
# rounding-exact, as for any generic input.
GENERIC_SHIFT = np.array([np.sqrt(2), -np.sqrt(3), np.sqrt(5)]) * 1e-2


@st.composite
def scenes(draw, max_triangles=4, receivers=4):
    """Random triangles in the cube [-1, 1]^3 (an open, possibly self-shadowing emitter) and
    receivers on a sphere of radius 1.6-3 around it with random normals."""
    k = draw(st.integers(1, max_triangles))
    v = np.array([draw(vectors()) for _ in range(3 * k)])
    c = v.reshape(k, 3, 3)
    cr = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    edges = np.stack([np.linalg.norm(c[:, (j + 1) % 3] - c[:, j], axis=1) for j in range(3)], 1)
    # well-shaped enough that the test is about the invariant, not about sliver handling
    assume((np.linalg.norm(cr, axis=1) > 0.05 * edges.max(1) ** 2).all() and edges.min() > 0.05)
    # no two triangles in one plane: coplanar overlapping triangles (such as one triangle and its
    # reverse-wound copy, a sheet of zero thickness) tie in the depth test, and which of them wins a
    # pixel is decided by the last bit of the depth, which moves with a translation or with how
    # numpy's SIMD loops meet the arrays' alignment (seen: 6e-4 against 0 for the same receiver
    # depending on which tests ran before). That is not the invariant under test.
    un = cr / np.linalg.norm(cr, axis=1)[:, None]
    for i in range(k):
        for j in range(i + 1, k):
            assume(not (abs(un[i] @ un[j]) > 1 - 1e-9 and abs(un[i] @ (c[j] - c[i, 0]).T).max() < 1e-9))
    pts = np.array([draw(directions()) * draw(st.floats(1.6, 3.0)) for _ in range(receivers)])
    nrm = np.array([draw(directions()) for _ in range(receivers)])
    return v, np.arange(3 * k).reshape(k, 3), pts + GENERIC_SHIFT, nrm


def mesh(v, t):
    return solver.mesh_from_arrays(np.asarray(v, float), np.asarray(t))[0]


def ff(method, em, pts, nrm, resolution=RES, **kw):
    r = solver.compute_irradiance(em, pts, nrm, exitance_w_m2=1.0, method=method, resolution=resolution,
                                  keep_matrix=True, **kw)
    for a in (r.irradiance, r.form_factor, r.patch_irradiance_sum, r.matrix):
        assert np.isfinite(a).all()
    return r


# ---------------------------------------------------------------------------------------------
# bounds
# ---------------------------------------------------------------------------------------------

@pytest.mark.slow
@settings(max_examples=100, **SETTINGS)
@given(scenes())
def test_form_factors_nonnegative_and_sum_at_most_one(scene):
    v, t, pts, nrm = scene
    em = mesh(v, t)
    for method in PROJECTED:
        r = ff(method, em, pts, nrm)
        assert (r.matrix >= 0).all(), method
        assert (r.form_factor <= 1 + 1e-12).all(), (method, r.form_factor.max())
    a = ff("analytic", em, pts, nrm)
    assert (a.matrix >= 0).all() and (a.matrix <= 1 + 1e-12).all()


@st.composite
def convex_polygons(draw):
    """A planar convex polygon (5-9 sides, fan-triangulated) of radius 0.3-1.5 anywhere near the
    receiver, which sits at the origin with a random normal."""
    m = draw(st.integers(5, 9))
    ang = np.sort(np.array([draw(st.floats(0, 2 * np.pi)) for _ in range(m)]))
    assume((np.diff(np.concatenate([ang, [ang[0] + 2 * np.pi]])) > 0.1).all())
    r = draw(st.floats(0.3, 1.5))
    n = draw(directions())
    u = unit(np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0]))
    w = np.cross(n, u)
    centre = draw(vectors(-2, 2))
    assume(abs(np.dot(centre, n)) > 0.05)  # the receiver is not in the polygon's plane
    poly = centre + r * (np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * w)
    tri = np.stack([np.zeros(m - 2, int), np.arange(1, m - 1), np.arange(2, m)], 1)
    if np.dot(n, -centre) < 0:  # front (right-hand normal) toward the receiver
        tri = tri[:, ::-1]
    return poly, tri, draw(directions())


@pytest.mark.slow
@settings(max_examples=150, **SETTINGS)
@given(convex_polygons())
def test_analytic_sum_at_most_one_for_a_planar_polygon(case):
    poly, tri, normal = case
    r = ff("analytic", mesh(poly, tri), np.zeros((1, 3)), normal[None])
    assert (r.matrix >= 0).all()
    assert r.form_factor[0] <= 1 + 1e-12


# ---------------------------------------------------------------------------------------------
# reciprocity
# ---------------------------------------------------------------------------------------------

XG, WG = np.polynomial.legendre.leggauss(12)
GS, GT = [a.ravel() for a in np.meshgrid((XG + 1) / 2, (XG + 1) / 2)]
GW = np.outer(WG, WG).ravel() / 4


@st.composite
def patch_pairs(draw):
    """Two parallelograms (sides 0.3-0.8, skewed) 2-4 apart, their normals within about 30 degrees
    of the line between them, each wholly in front of the other's plane (by 10 % of the distance)
    and, from every point of each, the other within 45 degrees of its normal (on the hemicube's top
    face, where the aliasing bound's pixel count is measured; the cone condition is convex in the
    receiver position, so checking the corners suffices). Then a random rigid motion."""
    dist = draw(st.floats(2.0, 4.0))
    d = draw(directions()) * dist

    def patch(centre, towards):
        n = unit(unit(towards) + 0.5 * draw(vectors()))
        u = np.cross(n, draw(directions()))
        assume(np.linalg.norm(u) > 0.2)
        u = unit(u)
        w = np.cross(n, u)
        a = u * draw(st.floats(0.3, 0.8))
        b = (w + draw(st.floats(-0.5, 0.5)) * u) * draw(st.floats(0.3, 0.8))
        c = centre - 0.5 * (a + b)
        return np.array([c, c + a, c + a + b, c + b]), n

    q1, n1 = patch(np.zeros(3), d)
    q2, n2 = patch(d, -d)
    assume(((q2 - q1.mean(0)) @ n1 > 0.1 * dist).all() and ((q1 - q2.mean(0)) @ n2 > 0.1 * dist).all())
    for qa, qb, n in ((q1, q2, n1), (q2, q1, n2)):
        rel = qb[None, :, :] - qa[:, None, :]
        assume((rel @ n > np.cos(np.pi / 4) * np.linalg.norm(rel, axis=2)).all())
    rot = draw(rotations())
    shift = draw(vectors(-5, 5))
    return q1 @ rot.T + shift, rot @ n1, q2 @ rot.T + shift, rot @ n2


def quad_mesh(q, facing_normal):
    t = np.array([[0, 1, 2], [0, 2, 3]])
    n = np.cross(q[1] - q[0], q[2] - q[0])
    if np.dot(n, facing_normal) < 0:
        t = t[:, ::-1]
    return mesh(q, t)


def gauss_points(q):
    return q[0] + GS[:, None] * (q[1] - q[0]) + GT[:, None] * (q[3] - q[0])


def projected_width(q, p, n):
    """Area and perimeter of quad q projected from p onto the plane at unit distance along n."""
    u = unit(np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0]))
    w = np.cross(n, u)
    d = q - p
    h = d @ n
    xy = np.stack([d @ u / h, d @ w / h], 1)
    x, y = xy[:, 0], xy[:, 1]
    area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    perim = np.linalg.norm(xy - np.roll(xy, -1, axis=0), axis=1).sum()
    return area, perim


def outline_bound(q, p, n, n_res):
    """Absolute outline bound D (module docstring) of quad q seen from p, normal n, on the top face."""
    from solver.formfactors.views import hemicube_tables
    u = unit(np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0]))
    w = np.cross(n, u)
    d = q - p
    xy = np.stack([d @ u, d @ w], 1) / (d @ n)[:, None] * (n_res / 2)  # in pixels
    lengths = np.linalg.norm(xy - np.roll(xy, -1, axis=0), axis=1)
    return hemicube_tables(n_res)[0].max() * (np.sqrt(2) * lengths + 2).sum()


def aliasing_bound(area, perim, n_res):
    """4 sigma relative aliasing error of an emitter with projected area and perimeter (top-face
    units: the face is 2 x 2) on an n_res hemicube (module docstring)."""
    px = n_res / 2
    return 4 * np.sqrt(perim * px / 12) / (area * px * px)


@pytest.mark.slow
@settings(max_examples=40, **SETTINGS)
@given(patch_pairs())
def test_reciprocity_between_patches(pair):
    q1, n1, q2, n2 = pair
    m1, m2 = quad_mesh(q1, n1), quad_mesh(q2, n2)
    g1, g2 = gauss_points(q1), gauss_points(q2)
    A1 = np.linalg.norm(np.cross(q1[1] - q1[0], q1[3] - q1[0]))
    A2 = np.linalg.norm(np.cross(q2[1] - q2[0], q2[3] - q2[0]))
    N1, N2 = np.tile(n1, (len(g1), 1)), np.tile(n2, (len(g2), 1))
    f12 = ff("analytic", m2, g1, N1).irradiance @ GW
    f21 = ff("analytic", m1, g2, N2).irradiance @ GW
    assert f12 > 0 and f21 > 0
    assert A1 * f12 == pytest.approx(A2 * f21, rel=1e-8)
    # the hemicube at N = 128: each receiver's error is within the aliasing bound of the other patch
    # seen from the middle of its own (the grid means are weighted means of those errors)
    n_res = 128
    h12 = ff("hemicube", m2, g1, N1, resolution=n_res).irradiance @ GW
    h21 = ff("hemicube", m1, g2, N2, resolution=n_res).irradiance @ GW
    tol12 = aliasing_bound(*projected_width(q2, q1.mean(0), n1), n_res)
    tol21 = aliasing_bound(*projected_width(q1, q2.mean(0), n2), n_res)
    assert A1 * h12 == pytest.approx(A2 * h21, rel=2 * (tol12 + tol21))


# ---------------------------------------------------------------------------------------------
# invariance under rigid motions and scaling
# ---------------------------------------------------------------------------------------------

@pytest.mark.slow
@settings(max_examples=60, **SETTINGS)
@given(scenes(), vectors(-1e4, 1e4))
def test_translation_invariance(scene, shift):
    v, t, pts, nrm = scene
    a, b = mesh(v, t), mesh(v + shift, t)
    for method in ("analytic",) + PROJECTED:
        fa = ff(method, a, pts, nrm).irradiance
        fb = ff(method, b, pts + shift, nrm).irradiance
        np.testing.assert_allclose(fb, fa, rtol=1e-9, atol=1e-13, err_msg=method)


@pytest.mark.slow
@settings(max_examples=60, **SETTINGS)
@given(scenes(), st.sampled_from(range(24)), vectors(-3, 3))
def test_rotation_invariance_cube_group(scene, k, shift):
    """The 24 rotations of the cube map world axes onto world axes, so the hemicube's tangent frame
    (the world axis least aligned with the normal, views.tangent_frames) turns with the scene, up to
    a quarter or half turn about the normal that the symmetric pixel grid does not see: the result
    is the same to rounding. Not when two components of the normal tie in magnitude (such as
    (1, -1, 1) / sqrt 3): argmin then takes the first axis, which the rotation need not map onto the
    first axis, and the grid turns by another angle (measured: up to 12 % at N = 64, within the
    aliasing error); such normals are left out."""
    v, t, pts, nrm = scene
    mag = np.sort(np.abs(nrm), axis=1)
    assume((np.diff(mag, axis=1) > 1e-9).all())
    rot = CUBE_ROTATIONS[k]
    a, b = mesh(v, t), mesh(v @ rot.T + shift, t)
    for method in ("analytic", "hemicube", "paper"):
        fa = ff(method, a, pts, nrm).irradiance
        fb = ff(method, b, pts @ rot.T + shift, nrm @ rot.T).irradiance
        np.testing.assert_allclose(fb, fa, rtol=1e-9, atol=1e-13, err_msg=method)


@st.composite
def facing_quads(draw):
    """One planar quad (2 triangles) wholly above the horizon of a receiver at the origin with normal
    +z, within 40 degrees of the normal, facing it: the emitter the aliasing bound is written for."""
    d = draw(st.floats(1.0, 3.0))
    theta = draw(st.floats(0, np.radians(40)))
    phi = draw(st.floats(0, 2 * np.pi))
    c = d * np.array([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
    n = draw(directions())
    n = n if np.dot(n, -c) > 0 else -n
    assume(np.dot(n, -unit(c)) > 0.5)  # seen at most 60 degrees off its normal
    u = np.cross(n, draw(directions()))
    assume(np.linalg.norm(u) > 0.1)
    u = unit(u)
    w = np.cross(n, u)
    a, b = draw(st.floats(0.3, 1.0)), draw(st.floats(0.3, 1.0))
    q = c + np.array([[-a, -b], [a, -b], [a, b], [-a, b]]) @ np.stack([u, w]) / 2
    # wholly on the hemicube's top face (the plane the aliasing bound is measured on)
    assume((q[:, 2] > 0.2).all() and (np.abs(q[:, :2]) < 0.98 * q[:, 2:]).all())
    return q, n


@pytest.mark.slow
@settings(max_examples=60, **SETTINGS)
@given(facing_quads(), rotations())
def test_rotation_invariance_general(case, rot):
    q, n = case
    p, z = np.zeros((1, 3)), np.array([[0, 0, 1.0]])
    a = quad_mesh(q, n)
    b = quad_mesh(q @ rot.T, rot @ n)
    tol = 2 * outline_bound(q, p[0], z[0], RES)  # each of the two within D of the exact value
    for method in ("analytic", "hemicube", "focused", "hybrid"):
        fa = ff(method, a, p, z).irradiance[0]
        fb = ff(method, b, p @ rot.T, z @ rot.T).irradiance[0]
        if method in ("analytic", "hybrid"):  # hybrid: analytic x visibility 1 (nothing occludes)
            assert fb == pytest.approx(fa, rel=1e-9), method
        else:  # focused sees the quad larger than the top face does, so D holds for it too
            assert abs(fb - fa) <= tol, method


@pytest.mark.slow
@settings(max_examples=60, **SETTINGS)
@given(scenes(), st.floats(-3, 3))
def test_scaling_lengths_scales_irradiance(scene, log_s):
    v, t, pts, nrm = scene
    s = 10.0 ** log_s
    a, b = mesh(v, t), mesh(v * s, t)
    for method in ("analytic",) + PROJECTED:
        ra = solver.compute_irradiance(a, pts, nrm, flux_lm=1000.0, method=method, resolution=RES)
        eb = solver.compute_irradiance(b, pts * s, nrm, flux_lm=1000.0, method=method,
                                       resolution=RES).irradiance
        assert np.isfinite(eb).all()
        # absolute floor: a form factor is a sum of O(1) edge terms (analytic) or pixel weights, so
        # its rounding is ~1e-16 absolute, i.e. 1e-13 x the exitance M = flux / area with margin
        # (a grazing sliver of F = 5.6e-9 moves by 1.8e-17 = 3e-9 of itself)
        m = ra.exitance.max()
        np.testing.assert_allclose(eb * s * s, ra.irradiance, rtol=1e-9, atol=1e-13 * m, err_msg=method)


# ---------------------------------------------------------------------------------------------
# convergence in resolution
# ---------------------------------------------------------------------------------------------

@pytest.mark.slow
@settings(max_examples=60, **SETTINGS)
@given(facing_quads())
def test_hemicube_error_falls_with_resolution(case):
    q, n = case
    em = quad_mesh(q, n)
    p, z = np.zeros((1, 3)), np.array([[0, 0, 1.0]])
    exact = point_triangle_form_factors(p, z, em.corners).sum()
    errors, bounds = [], []
    for n_res in (16, 64, 256):
        got = ff("hemicube", em, p, z, resolution=n_res).irradiance[0]
        errors.append(abs(got - exact))
        bounds.append(outline_bound(q, p[0], z[0], n_res) + 1e-12)
    assert all(e <= b for e, b in zip(errors, bounds)), (errors, bounds)
    assert bounds[2] < bounds[1] < bounds[0]


# ---------------------------------------------------------------------------------------------
# occluders (issue 13): they only lower a form factor, and only where they are in the way
# ---------------------------------------------------------------------------------------------

def _perp(u, w):
    """w minus its component along the unit vector u."""
    return w - (w @ u) * u


@st.composite
def occluded_scenes(draw):
    """A random scene (scenes()) and one occluder triangle placed for its first receiver p, with u
    the unit vector from p to the lamp's bounding sphere (centre c = the vertices' mean, radius R =
    the farthest vertex; any sphere holding the lamp will do), d = |c - p| > R, sin(a) = R / d:
    - blocking: perpendicular to u at s = t (d - R), t in [1e-3, 1 - 1e-3] (from next to the
      receiver to next to the lamp: the occluder distance), an equilateral triangle of inradius
      1.05 s tan(a) around the axis, turned by a random angle in its plane: every ray from p to a
      lamp point (u-component >= d - R > s) crosses it inside the cone: F = 0 exactly;
    - anywhere: three random corners within 3 of p: F can only drop;
    - below: every corner strictly below p's horizon (n . (x - p) <= -0.05): nothing changes;
    - behind: every corner at u-component >= d + R + 0.05, farther than any lamp point;
    - beside: every corner in the half-space (x - p) . m >= 0.05 with m at 90 + a + margin degrees
      from u, which the cone to the sphere (half-angle a) meets only at p: off the line of sight.
    Only receiver 0 is placed for; the other three are checked for "only lowers"."""
    v, t, pts, nrm = draw(scenes())
    c = v.mean(0)
    r = np.linalg.norm(v - c, axis=1).max()
    p, n = pts[0], nrm[0]
    d = np.linalg.norm(c - p)
    assume(d > 1.05 * r)
    u = (c - p) / d
    alpha = np.arcsin(r / d)
    mode = draw(st.sampled_from(["blocking", "anywhere", "below", "behind", "beside"]))
    w = [draw(vectors(-3, 3)) for _ in range(3)]
    if mode == "blocking":
        frac = draw(st.floats(1e-3, 1 - 1e-3))
        s = frac * (d - r)
        rho = 1.05 * s * np.tan(alpha)
        e1 = unit(_perp(u, draw(directions())))
        assume(np.isfinite(e1).all())
        e2 = np.cross(u, e1)
        phi = draw(st.floats(0, 2 * np.pi)) + np.array([0, 2, 4]) * np.pi / 3
        occ = p + s * u + 2 * rho * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
    elif mode == "anywhere":
        occ = p + np.array(w)
    elif mode == "below":
        occ = np.array([p + _perp(n, wk) - (0.05 + abs(wk[0])) * n for wk in w])
    elif mode == "behind":
        occ = np.array([p + _perp(u, wk) + (d + r + 0.05 + abs(wk[0])) * u for wk in w])
    else:
        beta = draw(st.floats(0, 1)) * (0.5 * np.pi - alpha - 0.05)
        e = unit(_perp(u, draw(directions())))
        assume(np.isfinite(e).all() and 0.5 * np.pi - alpha > 0.1)
        m = -np.cos(beta) * u + np.sin(beta) * e
        occ = np.array([p + _perp(m, wk) + (0.05 + abs(wk[0])) * m for wk in w])
    cr = np.linalg.norm(np.cross(occ[1] - occ[0], occ[2] - occ[0]))
    assume(cr > 1e-3 * max(np.linalg.norm(occ - np.roll(occ, 1, 0), axis=1).max() ** 2, 1e-12))
    return v, t, pts, nrm, occ, mode


# Hypothesis draws receiver normals such as (0, 1, 1.1e-308): a vertex's w in a face is then
# subnormal, and raster.py's per-vertex projection 1 / w overflows (a RuntimeWarning). That value is
# used only by pairs wholly beyond the near plane, which such a vertex is not; the outputs are
# checked finite (ff) and the warning is silenced here.
@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@settings(max_examples=60, **SETTINGS)
@given(occluded_scenes())
def test_an_occluder_only_lowers_and_only_where_it_is_in_the_way(case):
    """Per (receiver, lamp triangle): with the occluder <= without (a pixel can only be lost to it;
    1e-12 relative for hybrid's ratio of sums), = 0 for receiver 0 when it blocks the whole cone,
    and bit for bit unchanged there when it is below the horizon, behind the lamp or beside."""
    v, t, pts, nrm, occ, mode = case
    em = mesh(v, t)
    oc = solver.mesh_from_arrays(occ, np.array([[0, 1, 2]]), name="occluder")[0]
    for method in PROJECTED:
        free = ff(method, em, pts, nrm).matrix
        got = ff(method, em, pts, nrm, occluders=[oc]).matrix
        assert (got <= free * (1 + 1e-12) + 1e-300).all(), (method, mode, (got - free).max())
        if mode == "blocking":
            assert (got[0] == 0).all(), (method, got[0].sum(), free[0].sum())
        elif mode != "anywhere":
            np.testing.assert_array_equal(got[0], free[0], err_msg=f"{method} {mode}")
