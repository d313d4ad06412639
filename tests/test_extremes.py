"""Numerical stability at the extremes: each corner of the input space against a reference, with a
stated tolerance, and never a NaN or an inf in any output (docs/stability.md has the table).

"Lamp size" below is the diameter 2R of the emitter's bounding sphere (solver.core.mesh.bounding_sphere);
the solver's own length scales (the near plane 1e-6 R, the focused view's FOCUS_MIN_DISTANCE R) are
relative to R.

References: the closed forms of references/closed_forms.py (Modest #10, #11, #15, #19), Lambert's polygon
formula (closed_forms.lambert_polygon, independent of solver/formfactors/analytic.py), the analytic method on a
convex or unoccluded mesh (exact for it), the ray-traced quadrature of references/brute_force.py (its own
error estimate), a converged run, or the same scene computed another way (scaled, moved, welded).

Tolerances of the projected methods (hemicube, focused, paper, hybrid), from the pixel geometry:
- row0(N): when an emitter fills the receiver's view down to a thin band above the horizon that lies
  inside the side faces' first pixel row, only that row can be wrong: |error| <= its total weight
  (deterministic). The paper rule weighs every pixel 1 / (3 N^2), so its bound is 4 N / (3 N^2).
- aliasing_tol(k): an emitter k pixels across, outline in random phase with the pixel grid, has a
  relative error of standard deviation 0.58 k^-1.5; 4 sigma (tests/test_form_factors.py).
- lamp_alias_tol: for a lamp seen from near (many tubes at many distances), the fully correlated
  (linear) sum over triangles of the analytic factor F_j times 4 * 0.58 k_j^-1.5, k_j the tube's
  apparent width at the triangle's distance, in pixels (at most N). Linear, so it holds without any
  assumption of independence between triangles.

Measured errors: every check goes through check(row, method, error, tolerance), which with
HEMILUX_STABILITY_REPORT=FILE set appends "row, method, error, tolerance" to FILE (tab-separated);
docs/stability.md's table is the per-row maximum of a run of this file:

    HEMILUX_STABILITY_REPORT=/tmp/stab.tsv .venv/bin/python -m pytest tests/test_extremes.py -q

The four solver bugs these tests found (docs/stability.md, "Bugs found") are fixed; their tests stay
as regression tests.
"""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from references import brute_force as bf
from references import closed_forms as cf
import solver
from solver.formfactors.analytic import point_triangle_form_factors
from solver.core.lamps import spiral_cfl, spiral_centreline, stick_3u, tube_mesh
from solver.core.mesh import bounding_sphere, triangle_geometry
from solver.formfactors.views import hemicube_tables

ROOT = Path(__file__).absolute().parent.parent
PROJECTED = ("hemicube", "focused", "paper", "hybrid")
METHODS = ("analytic",) + PROJECTED
TUBE_D = 0.009  # spiral_cfl's tube diameter


# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------

REPORT = os.environ.get("HEMILUX_STABILITY_REPORT")


def check(row, method, error, tol, what="abs"):
    """Assert error <= tol and record it (module docstring). what: 'abs' or 'rel'."""
    error, tol = float(abs(error)), float(tol)
    if REPORT:
        with open(REPORT, "a") as f:
            f.write(f"{row}\t{method}\t{error:.3e}\t{tol:.3e}\t{what}\n")
    assert error <= tol, f"{row} / {method}: {what} error {error:.3e} > {tol:.3e}"


def rel_err(got, ref):
    got, ref = np.asarray(got, float), np.asarray(ref, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.where(ref != 0, np.abs(got / np.where(ref != 0, ref, 1) - 1), np.abs(got))
    return float(e.max())


def mesh(v, t, name="mesh"):
    return solver.mesh_from_arrays(np.asarray(v, float), np.asarray(t), name=name)[0]


def run(emitter, points, normals, method, resolution=None, **kw):
    """compute_irradiance with keep_matrix, checking that no output holds a NaN or an inf."""
    kw.setdefault("exitance_w_m2", 1.0)
    r = solver.compute_irradiance(emitter, np.atleast_2d(points), np.atleast_2d(normals), method=method,
                                  resolution=resolution, keep_matrix=True, **kw)
    for name in ("irradiance", "form_factor", "patch_irradiance_sum", "exitance", "matrix"):
        a = getattr(r, name)
        assert np.isfinite(a).all(), f"{method}: {name} is not finite"
    assert (r.matrix >= 0).all(), method
    return r


def F(emitter, points, normals, method, resolution=None, **kw):
    return run(emitter, points, normals, method, resolution, **kw).irradiance


def rows_weight(n, rows):
    """Total weight of the first `rows` pixel rows of the four side faces of an n hemicube: the rest
    of the hemicube is what a receiver sees through the square loop at height 2 rows / n around it,
    i.e. the centred 2 x 2 square at that height (Modest #10)."""
    return 1.0 - float(cf.element_to_parallel_rectangle_centred(2.0, 2.0, 2.0 * rows / n))


def row0(n):
    return rows_weight(n, 1)


def test_row0_is_the_first_side_row_of_the_tables():
    assert row0(64) == pytest.approx(4 * hemicube_tables(64)[1][0].sum(), rel=1e-9)


def hemicube_res(method, n):
    """Resolution of the hemicube actually used: focused and hybrid fall back to a finer one near
    the lamp (read from the solver, which the lead is tuning)."""
    from solver.solves import direct as irr
    if method in ("focused", "hybrid"):
        return irr.fallback_resolution(n) if hasattr(irr, "fallback_resolution") else n
    return n + (n % 2)


def aliasing_tol(k):
    return 4 * 0.58 * max(k, 1.0) ** -1.5 + 1e-9


def lamp_alias_tol(ff_row, centroids, point, n, width):
    """Linear per-triangle aliasing bound (module docstring) for one receiver."""
    d = np.maximum(np.linalg.norm(centroids - point, axis=1), 1e-300)
    k = np.clip(0.5 * n * width / d, 1.0, n)
    return float((ff_row * 4 * 0.58 * k ** -1.5).sum())


def rotation(a, b, c):
    ca, sa, cb, sb, cc, sc = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
    rz = np.array([[ca, -sa, 0], [sa, ca, 0], [0, 0, 1]])
    ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    rx = np.array([[1, 0, 0], [0, cc, -sc], [0, sc, cc]])
    return rz @ ry @ rx


GENERIC = rotation(0.3, 0.7, 1.1)  # no edge of a rotated axis-aligned mesh is parallel to a pixel row


@pytest.fixture(scope="module")
def lamp():
    return spiral_cfl()


@pytest.fixture(scope="module")
def lamp_receivers():
    """Receivers around the spiral: desk points, beside the lamp, on the axis inside it, above."""
    pts = np.array([[0.0, 0, -0.5], [0.3, 0.1, -0.5], [0, 0.2, -0.05], [0.0, 0.0, 0.0], [0.05, 0.03, 0.01]])
    nrm = np.array([[0, 0, 1.0], [0, 0, 1], [0, -1, 0.5], [1, 0, 0], [0, 0, -1]])
    return pts, nrm / np.linalg.norm(nrm, axis=1)[:, None]


# ---------------------------------------------------------------------------------------------
# 1. receivers near, on and inside the emitter
# ---------------------------------------------------------------------------------------------

def near_square(c):
    """A unit square at z = 1 facing down, rotated 0.4 rad and off-centre so that no edge or
    diagonal is aligned with the pixel grid; receiver c below it, normal +z. Reference: Lambert's
    polygon formula (independent implementation). d_min = distance from the foot to the nearest edge."""
    v, t = cf.rectangle_mesh(np.array([-0.5, -0.5, 1.0]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]),
                             np.zeros(3))
    rot = rotation(0.4, 0, 0)
    v = v @ rot.T + [0.07, -0.04, 0]
    p = np.array([0.0, 0, 1.0 - c])
    exact = sum(cf.lambert_polygon(p, [0, 0, 1.0], v[tri]) for tri in t)
    # distance of the foot of the receiver to the square's edges (square of half-side 0.5)
    local = rot.T @ (np.array([0.0, 0, 0]) - [0.07, -0.04, 0])
    d_min = 0.5 - np.abs(local[:2]).max()
    return mesh(v, t), p, exact, d_min


NEAR = [1e-6, 1e-5, 1e-4, 1e-3, 1e-2]


@pytest.mark.parametrize("c_rel", NEAR)
def test_near_flat_emitter_exact_methods(c_rel):
    """analytic and hybrid (its visibility is 1: nothing hides the square) are exact at any height;
    the closed form Modest #10 checks the reference itself on the centred square."""
    em, p, exact, _ = near_square(c_rel * 2 * bounding_sphere(near_square(1)[0].vertices)[1])
    for method in ("analytic", "hybrid"):
        check("near flat emitter", method, rel_err(F(em, p, [0, 0, 1.0], method, 64)[0], exact), 1e-9, "rel")
    c = c_rel * np.sqrt(2)
    centred = cf.case_rectangle_centred(1.0, 1.0, 1.0)
    got = F(mesh(centred.vertices, centred.triangles), [0, 0, 1 - c], [0, 0, 1.0], "analytic")[0]
    check("near flat emitter", "analytic (Modest #10)",
          rel_err(got, cf.element_to_parallel_rectangle_centred(1, 1, c)), 1e-9, "rel")


@pytest.mark.parametrize("method", ["hemicube", "focused", "paper"])
@pytest.mark.parametrize("c_rel", NEAR)
def test_near_flat_emitter_projected(method, c_rel):
    """The square fills the view except a band above the horizon of elevation
    <= atan(sqrt(2) c / d_min); at N = 32 that band lies in the side faces' first row, so the error is
    at most that row's weight (paper: 4 N / (3 N^2))."""
    n = 32 if method != "focused" else 16  # focused falls back to a 2x hemicube this close
    em, p, exact, d_min = near_square(c_rel * 2 * bounding_sphere(near_square(1)[0].vertices)[1])
    c = 1.0 - p[2]
    nh = hemicube_res(method, n)
    assert np.sqrt(2) * c / d_min <= 2 / nh  # the band is inside row 0
    got = F(em, p, [0, 0, 1.0], method, n)[0]
    tol = 4 * nh / (3 * nh * nh) if method == "paper" else row0(nh)
    check("near flat emitter", f"{method} {n}", got - exact, tol + 1e-12)


NEAR_SWEEP = np.logspace(-6, -2, 41)


def test_hemicube_watertight_near_large_triangles():
    """The axis-aligned centred square: its diagonal runs through pixel centres of the top face,
    which the top-left fill rule must give to exactly one of the two triangles at every distance.
    Tolerance row0(64): the outline is in the first side row for every c <= 1e-2 (2c < 2/64).
    Regression: before 173bdb0 the inside test used barycentric coordinates rounded differently in
    the two triangles, and at 10 of these 41 distances both dropped the diagonal's pixels (-0.8 %)."""
    case = cf.case_rectangle_centred(1, 1, 1.0)
    em = mesh(case.vertices, case.triangles)
    pts = np.column_stack([np.zeros((len(NEAR_SWEEP), 2)), 1 - NEAR_SWEEP])
    got = F(em, pts, np.tile([0, 0, 1.0], (len(pts), 1)), "hemicube", 64)
    exact = cf.element_to_parallel_rectangle_centred(1, 1, NEAR_SWEEP)
    bad = np.abs(got - exact) > row0(64)
    worst = np.abs(got - exact).max()
    assert not bad.any(), f"{bad.sum()} of {len(bad)} distances lose pixels, worst {worst:.2e}"
    check("near flat emitter", "hemicube 64, shared edge through pixel centres", worst, row0(64))


def _square_pair(eps):
    """Emitting square A (near_square: z = 1, facing down, generic in-plane rotation) and a larger
    emitting square B behind it (z = 2); receiver eps under A, facing it. A fills the upper hemisphere
    but for a band of elevation <= sqrt(2) eps / d_min and hides B: F = F_A (Lambert)."""
    em_a, p, exact, d_min = near_square(eps)
    a = em_a.vertices
    b = a * [2, 2, 1] + [0, 0, 1]
    t = em_a.triangles
    return mesh(np.vstack([a, b]), np.vstack([t, t + len(a)])), p, exact, d_min


def test_receiver_closer_than_the_near_plane():
    """Receiver 1e-9 m (5e-10 R) under square A, facing it (_square_pair). Regression: with a fixed
    near plane of 1e-6 R (before 78548b2) A was clipped away: the hemicube saw B through it (0.55
    instead of 1) and hybrid kept A's analytic factor with B's visibility 1 (sum 1.55 > 1)."""
    em, p, exact, _ = _square_pair(1e-9)
    for method in ("hemicube", "hybrid"):
        got = F(em, p, [0, 0, 1.0], method, 32)[0]
        assert got <= 1 + 1e-12, method
        check("closer than the near plane", method, got - exact, row0(hemicube_res(method, 32)))


@pytest.mark.parametrize("eps", [1e-13, 1e-15])
def test_receiver_within_rounding_of_a_surface_it_faces(eps):
    """A receiver 1e-13 or 1e-15 m (6e-14 R, 6e-16 R: the rounding of a point computed on the surface)
    under square A, facing it. Either reading is acceptable, on A's plane (A edge-on, B visible:
    0.548, what every method gives at eps = 0) or in front of it (A fills the view: 1), but the
    methods must agree on one, and no form factor may exceed 1."""
    em, p, _, _ = _square_pair(eps)
    got = {m: F(em, p, [0, 0, 1.0], m, 32)[0] for m in ("hemicube", "focused", "hybrid")}
    for m, f in got.items():
        assert f <= 1 + 1e-12, (m, f)
    check("within rounding of the surface", "hybrid vs hemicube", got["hybrid"] - got["hemicube"],
          row0(hemicube_res("hybrid", 32)) + row0(32))


def test_receiver_just_beyond_the_near_plane():
    """The same scene 1e-6 lamp sizes under A (lamp size 2R = 3.1 m: 3.1e-6 m = 2e-6 R, the near
    plane is at 1e-6 R): every method right, to the first side row."""
    em0 = _square_pair(1.0)[0]
    em, p, exact, _ = _square_pair(1e-6 * 2 * bounding_sphere(em0.vertices)[1])
    for method in ("hemicube", "focused", "hybrid"):
        n = 32 if method == "hemicube" else 16
        got = F(em, p, [0, 0, 1.0], method, n)[0]
        assert got <= 1 + 1e-12, method
        check("just beyond the near plane", f"{method} {n}", got - exact, row0(hemicube_res(method, n)))


@pytest.mark.parametrize("d_rel", [1e-6, 1e-4, 1e-2])
def test_near_tube_closed_form(d_rel):
    """Element facing the middle of a tube (r = 1, l = 10, lamp size 2r) from d_rel lamp sizes off its
    surface: analytic on the visible arc, Richardson-extrapolated in the facet count, against
    2 x Modest #15 (closed_forms.element_to_cylinder_middle) to 1e-9."""
    r, l = 1.0, 10.0
    h = r + d_rel * 2 * r
    p, n = np.array([[h, 0, 0.0]]), np.array([[-1.0, 0, 0]])

    def f(m):
        return point_triangle_form_factors(p, n, cf.visible_tube_arc(h, -l / 2, l / 2, r, m)).sum()

    got = (4 * f(1024) - f(512)) / 3
    assert np.isfinite(got)
    exact = cf.element_to_cylinder_middle(h, l, r)
    check("near tube", "analytic (Modest #15)", rel_err(got, exact), 1e-9, "rel")


@pytest.fixture(scope="module")
def generic_tube():
    """A capped 32-gon tube (d = 12 mm, l = 100 mm) turned to a generic orientation; analytic is
    exact for it (convex). Returns the mesh, a facet-quad centre near mid-length and its normal."""
    v, t = cf.cylinder_mesh(np.array([0, 0, -0.05]), np.array([0, 0, 0.05]), 0.006, segments=32,
                            length_segments=8, capped=True)
    em = mesh(v @ GENERIC.T, t)
    cen, nrm, _ = triangle_geometry(em.corners)
    local_z = (cen @ GENERIC)[:, 2]
    side = np.abs((nrm @ GENERIC)[:, 2]) < 0.5
    j = np.argmin(np.abs(local_z) + 10 * ~side)
    return em, 0.5 * (em.corners[j, 0] + em.corners[j, 2]), nrm[j]


@pytest.mark.parametrize("method", ["hemicube", "focused", "hybrid"])
@pytest.mark.parametrize("d_rel", [1e-6, 1e-4, 1e-3, 1e-2])
def test_near_tube_mesh(generic_tube, method, d_rel):
    em, q, nq = generic_tube
    R = bounding_sphere(em.vertices)[1]
    p = q + d_rel * 2 * R * nq
    ref = run(em, p, -nq, "analytic")
    n = 128 if method == "hemicube" else 64  # the others fall back to a 128 hemicube this close
    got = F(em, p, -nq, method, n)[0]
    cen = triangle_geometry(em.corners)[0]
    tol = lamp_alias_tol(ref.matrix[0], cen, p, hemicube_res(method, n), 0.012)
    check("near tube", f"{method} {n}", got - ref.irradiance[0], tol + 1e-9)


def _between_turns():
    """A point on the helix cylinder midway between two adjacent turns (1 mm from each tube, 2 mm
    gap), facing out, and a point on the lamp axis facing +x: both inside the bounding sphere."""
    cl = spiral_centreline()
    r = np.hypot(cl[:, 0], cl[:, 1])
    k = np.argmin(np.abs(cl[:, 2]) + 10 * np.abs(r - 0.02))
    ang = np.arctan2(cl[k, 1], cl[k, 0])
    pts = np.array([[0.02 * np.cos(ang), 0.02 * np.sin(ang), cl[k, 2] + 0.0055], [0.0, 0, 0]])
    nrm = np.array([[np.cos(ang), np.sin(ang), 0], [1.0, 0, 0]])
    return pts, nrm


@pytest.fixture(scope="module")
def inside_lamp(lamp):
    pts, nrm = _between_turns()
    refs = [bf.form_factor_quadrature_mesh(p, n, lamp.vertices, lamp.triangles) for p, n in zip(pts, nrm)]
    ana = run(lamp, pts, nrm, "analytic")
    return pts, nrm, refs, ana


@pytest.mark.slow
@pytest.mark.parametrize("method,n", [("hemicube", 128), ("hemicube", 256), ("hybrid", 128),
                                      ("focused", 64), ("paper", 256)])
def test_receiver_between_the_tubes(lamp, inside_lamp, method, n):
    """Inside the bounding sphere: focused and hybrid fall back to the hemicube; against the
    ray-traced quadrature (its error estimate x 3), tolerance lamp_alias_tol. The paper rule is
    biased by design (README): only finite and within [0, 1] here."""
    pts, nrm, refs, ana = inside_lamp
    r = run(lamp, pts, nrm, method, n)
    if method in ("focused", "hybrid"):
        assert r.decisions["hemicube_receivers"] == len(pts) and r.decisions["focused_receivers"] == 0
    cen = triangle_geometry(lamp.corners)[0]
    for i, ref in enumerate(refs):
        got = r.irradiance[i]
        assert 0 <= got <= 1 + 1e-12
        if method == "paper":
            continue
        tol = lamp_alias_tol(ana.matrix[i], cen, pts[i], hemicube_res(method, n), TUBE_D) + 3 * ref.stderr
        check("between the tubes", f"{method} {n}", got - ref.value, tol)


@pytest.mark.slow
def test_analytic_inside_the_lamp_ignores_occlusion(lamp, inside_lamp):
    """analytic has no occlusion: inside a self-shadowing lamp it overestimates and its sum may
    exceed 1 (documented; auto never picks it for such a lamp)."""
    pts, nrm, refs, ana = inside_lamp
    assert all(ana.irradiance[i] > refs[i].value for i in range(len(refs)))
    below = run(lamp, [0, 0, -0.03], [0, 0, 1.0], "analytic")
    assert below.form_factor[0] > 1.0  # 1.097: light from tubes behind tubes counted
    auto = run(lamp, pts, nrm, "auto")
    assert auto.method != "analytic"


def _touching(lamp, vertex_ids):
    """Triangles that contain all the given vertices (an edge's two, a vertex's one)."""
    has = np.ones(len(lamp.triangles), dtype=bool)
    for v in vertex_ids:
        has &= (lamp.triangles == v).any(1)
    return np.nonzero(has)[0]


@pytest.mark.slow
@pytest.mark.parametrize("where", ["centroid", "edge", "vertex"])
def test_receiver_on_the_lamp_surface(lamp, where):
    """Receivers exactly on the spiral's surface, facing out (normal of the triangle they lie on).
    The triangles through the point are edge-on and contribute 0; the result is finite and, against
    the same receiver moved 1e-6 lamp sizes out (escape's own offset is 1e-6 R):
    - analytic: on a centroid every neighbour is at least ell (the shortest edge / 3) away, so
      |F(0) - F(d)| <= d / ell; on an edge or a vertex a touching neighbour tilted by phi toward the
      receiver is a wedge that is edge-on at d = 0 but at d > 0 covers up to (1 - cos phi) / 2 (a
      half-plane tilted by phi): the jump is at most the sum of that over the touching triangles;
    - the projections may in addition flip pixel decisions (hybrid: the centroid test of a far
      triangle smaller than a pixel, measured 2.9e-4): twice lamp_alias_tol (each value within it)."""
    cen, nrm, _ = triangle_geometry(lamp.corners)
    rng = np.random.default_rng(5)
    idx = rng.choice(len(cen), 4, replace=False)
    c = lamp.corners[idx]
    pts = {"centroid": cen[idx], "edge": 0.5 * (c[:, 0] + c[:, 1]), "vertex": c[:, 0]}[where]
    R = bounding_sphere(lamp.vertices)[1]
    d = 1e-6 * 2 * R
    ell = np.linalg.norm(c - np.roll(c, 1, axis=1), axis=2).min() / 3
    ana = run(lamp, pts, nrm[idx], "analytic")
    for method, n in [("analytic", None), ("hemicube", 64), ("hybrid", 32), ("focused", 32)]:
        on = F(lamp, pts, nrm[idx], method, n)
        off = F(lamp, pts + d * nrm[idx], nrm[idx], method, n)
        for i in range(len(idx)):
            tol = d / ell
            if where != "centroid":
                touch = _touching(lamp, lamp.triangles[idx[i], :2] if where == "edge"
                                  else lamp.triangles[idx[i], :1])
                tilt = np.clip(nrm[touch] @ nrm[idx[i]], -1, 1)
                tol += ((1 - tilt) / 2).sum()
            if method != "analytic":
                tol += 2 * lamp_alias_tol(ana.matrix[i], cen, pts[i], hemicube_res(method, n), TUBE_D)
            check(f"on the surface ({where})", method, on[i] - off[i], tol)


@pytest.mark.slow
def test_escape_receivers_on_the_surface(lamp):
    """compute_escape puts its receivers 1e-6 R off the surface: finite, and in the published range
    (tests/test_solver_api.py) at the minimum resolution too."""
    e = solver.compute_escape(lamp, method="hemicube", resolution=8, max_samples=40)
    assert np.isfinite(e.per_patch_self_ff).all() and 0 <= e.escape_fraction <= 1
    assert np.isfinite(e.standard_error)


@pytest.mark.slow
def test_escape_at_the_extremes(lamp):
    """compute_escape is a form factor, so it must not move when the lamp is shrunk to 1 mm, grown to
    98 m, moved 10 km away or given as float32 (the 9 mm tube at the origin is exact in float32 to
    3e-8 relative): 1e-9 (scaling: rounding only) and finite everywhere."""
    kw = dict(method="hemicube", resolution=16, max_samples=30)
    base = solver.compute_escape(lamp, **kw)
    variants = {"1 mm lamp": lamp.transformed(scale=1 / 49), "100 m lamp": lamp.transformed(scale=2000.0),
                "10 km from the origin": lamp.transformed(offset=(1e4, -7e3, 3e3)),
                "float32 input": mesh(lamp.vertices.astype(np.float32), lamp.triangles)}
    for row, m in variants.items():
        e = solver.compute_escape(m, **kw)
        assert np.isfinite(e.per_patch_self_ff).all() and np.isfinite(e.standard_error)
        tol = 1e-9 if row != "float32 input" else 1e-6
        check(row, "escape (hemicube 16)", e.self_form_factor - base.self_form_factor, tol)


# ---------------------------------------------------------------------------------------------
# 2. the horizon
# ---------------------------------------------------------------------------------------------

def test_emitter_wholly_below_the_horizon():
    """Case C3 of references/closed_forms.case_horizon (the emitter wholly below the horizon,
    where abs() of Lambert's signed edge sum would give 0.028), and spheres below or tangent to the
    plane from below: exactly 0."""
    c3 = cf.case_horizon("C3")
    scenes = [(mesh(c3.vertices, c3.triangles), c3.point, c3.normal)]
    for h in (-2.0, -1.0):
        v, t = cf.sphere_mesh(np.array([2.0, 0, h]), 1.0, 2)
        scenes.append((mesh(v, t), np.zeros(3), np.array([0, 0, 1.0])))
    for em, p, n in scenes:
        for method in METHODS:
            check("wholly below the horizon", method, F(em, p, n, method, 32)[0], 0.0)


def test_emitter_edge_on():
    """A square lying in the receiver's tangent plane (facing up or down) and one whose plane
    contains the receiver point: exactly 0 for every method."""
    o, z = np.zeros(3), np.array([0, 0, 1.0])
    polys = [cf.rectangle_polygon([1.0, -0.5, 0], [1.0, 0, 0], [0, 1.0, 0], f)
             for f in ([0, 0, 1.0], [0, 0, -1.0])]
    polys.append(cf.rectangle_polygon([1.0, 0, 0.5], [1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0]))
    for poly in polys:
        em = mesh(*cf.polygon_mesh(poly))
        for method in METHODS:
            check("edge-on", method, F(em, o, z, method, 32)[0], 0.0)


@pytest.mark.parametrize("name", ["C1", "C2"])
def test_emitter_straddling_the_horizon(name):
    """Cases C1 (half below) and C2 (tilted normal) of references/closed_forms.case_horizon.
    Reference: Lambert's formula on the clipped polygon (closed_forms.lambert_polygon, independent of the solver; it matches the
    printed 0.0278553824 = 2 Modest #11 and 0.2893651944 to their 10 decimals). analytic to 1e-9;
    the projected methods within aliasing_tol (the unit emitter spans about N/4 pixels at distance
    1 to 1.5); paper is biased (README) and only checked for finiteness."""
    case = cf.case_horizon(name)
    em = mesh(case.vertices, case.triangles)
    exact = case.mesh_exact
    assert abs(exact - case.exact) <= 6e-11
    n = 128
    check("straddling the horizon", "analytic (Lambert)",
          rel_err(F(em, case.point, case.normal, "analytic")[0], exact), 1e-9, "rel")
    for method in ("hemicube", "focused", "hybrid"):
        got = F(em, case.point, case.normal, method, n)[0]
        check("straddling the horizon", f"{method} {n}", rel_err(got, exact), aliasing_tol(n / 4), "rel")
    F(em, case.point, case.normal, "paper", n)


@pytest.mark.parametrize("height", [-1 + 1e-3, -0.5, 0.0, 1 - 1e-3, 1.0])
def test_sphere_crossing_the_horizon(height):
    """An icosphere (r = 1, 1280 triangles) at lateral 2: a sliver above the horizon (grazing),
    straddling, edge-on (Modest #17: centre in the plane), just above. analytic on the mesh against
    Lambert (independent) to 1e-9 and the mesh against Modest #19 to its polygon error (< 1.3e-2 at
    3 subdivisions, closed_forms.sphere_mesh); the projected methods against analytic within
    aliasing_tol (the sphere spans N/2 tan(asin(1/d)) top-face pixels) or, for the grazing sliver,
    within row0 (it lies entirely in the first row: F < 1e-9)."""
    v, t = cf.sphere_mesh(np.array([2.0, 0, height]), 1.0, 3)
    em = mesh(v, t)
    o, z = np.zeros(3), np.array([0, 0, 1.0])
    exact = F(em, o, z, "analytic")[0]
    row = "grazing (sphere sliver)" if height < -0.9 else "straddling the horizon"
    lam = cf.lambert_mesh(o, z, v, t)
    check(row, "analytic (Lambert)", exact - lam, 1e-9 * lam + 1e-18)
    if height > -0.9:
        modest = cf.element_to_sphere(height, 2.0)
        check(row, "analytic mesh (Modest #19)", rel_err(exact, modest), 1.3e-2, "rel")
    n = 128
    d = np.hypot(2.0, height)
    for method in ("hemicube", "focused", "hybrid"):
        got = F(em, o, z, method, n)[0]
        if height < -0.9:
            check(row, f"{method} {n}", got - exact, row0(hemicube_res(method, n)))
        else:
            k = 0.5 * n * np.tan(np.arcsin(1 / d))
            check(row, f"{method} {n}", rel_err(got, exact), aliasing_tol(k), "rel")


@pytest.mark.parametrize("delta", [0.0, 1e-6, 1e-4, 1e-2])
def test_grazing_wall(delta):
    """A unit square in the plane x = 1 with its lower edge delta above the horizon: the light
    arrives at grazing angles. Exact: 2 [Modest #11(a = 1 + delta) - Modest #11(a = delta)] with
    b = 1/2, c = 1 (superposition). analytic to 1e-9; hemicube and hybrid within aliasing_tol
    (the wall spans about N/6 pixels in height, test_form_factors.test_hemicube_wall_side_faces)."""
    poly = cf.rectangle_polygon([1.0, -0.5, delta], [0, 1.0, 0], [0, 0, 1.0], np.zeros(3))
    em = mesh(*cf.polygon_mesh(poly))
    exact = 2 * (cf.element_to_perpendicular_rectangle(1 + delta, 0.5, 1.0)
                 - (cf.element_to_perpendicular_rectangle(delta, 0.5, 1.0) if delta else 0.0))
    o, z = np.zeros(3), np.array([0, 0, 1.0])
    check("grazing (wall)", "analytic (Modest #11)", rel_err(F(em, o, z, "analytic")[0], exact), 1e-9, "rel")
    n = 256
    for method in ("hemicube", "focused", "hybrid"):
        got = F(em, o, z, method, n)[0]
        check("grazing (wall)", f"{method} {n}", rel_err(got, exact), aliasing_tol(n / 6), "rel")


# ---------------------------------------------------------------------------------------------
# 3. scale, position, triangle sizes, slivers, duplicates
# ---------------------------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("scale", [1 / 49, 2000.0])
def test_scale_1mm_lamp_to_100m_hall(lamp, lamp_receivers, scale):
    """The 49 mm spiral shrunk to 1 mm and grown to 98 m, receivers scaled with it, same flux:
    E scales as 1/s^2. Every length scale in the solver is relative (near plane, focus distance), so
    only rounding differs: 1e-12 relative (measured <= 1.3e-14)."""
    pts, nrm = lamp_receivers
    small = lamp.transformed(scale=scale)
    for method in METHODS:
        a = F(lamp, pts, nrm, method, 32, exitance_w_m2=None, flux_lm=1000.0)
        b = F(small, pts * scale, nrm, method, 32, exitance_w_m2=None, flux_lm=1000.0)
        check("1 mm lamp" if scale < 1 else "100 m lamp", method, rel_err(b * scale ** 2, a), 1e-12, "rel")


def hall_box(lo, hi):
    """A closed box with inward normals (a room)."""
    v = np.array([[x, y, z] for z in (lo[2], hi[2]) for y in (lo[1], hi[1]) for x in (lo[0], hi[0])], float)
    quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    t = np.array([[q[0], q[1], q[2]] for q in quads] + [[q[0], q[2], q[3]] for q in quads])
    return solver.Mesh(v, t[:, ::-1].copy(), None, "hall")


@pytest.mark.slow
def test_tiny_lamp_in_a_large_hall(lamp):
    """A 1 mm spiral 5 m above the floor of a 100 m x 100 m x 10 m hall (the hall as an occluder: its
    triangles are 1e6 times the lamp's), receivers on the floor, in a corner and on a wall. The hall
    hides nothing (its faces are behind the lamp or in the receivers' own planes): every method gives
    the same numbers with and without it. Against a converged run (focused at 768, which moves by
    <= 2e-4 from 384) within aliasing_tol of the tube's width in the focused image (0.18 N px)."""
    tiny = lamp.transformed(scale=1 / 49)
    hall = hall_box([-50, -50, -5], [50, 50, 5])
    assert solver.orientation(hall) == "inward"
    pts = np.array([[0, 0, -5.0], [30, -20, -5.0], [49, 49, -5.0], [0, -50, 0.0]])
    nrm = np.array([[0, 0, 1.0], [0, 0, 1], [0, 0, 1], [0, 1, 0]])
    ref = F(tiny, pts, nrm, "focused", 768, exitance_w_m2=None, flux_lm=1000.0)
    for method, n in [("auto", None), ("focused", 64), ("hybrid", 64)]:
        alone = run(tiny, pts, nrm, method, n, exitance_w_m2=None, flux_lm=1000.0)
        inside = run(tiny, pts, nrm, method, n, exitance_w_m2=None, flux_lm=1000.0, occluders=[hall])
        check("1 mm lamp in a 100 m hall", f"{method} with/without hall",
              rel_err(inside.irradiance, alone.irradiance), 1e-12, "rel")
        check("1 mm lamp in a 100 m hall", f"{alone.method} {alone.resolution}", rel_err(alone.irradiance, ref),
              aliasing_tol(0.18 * alone.resolution), "rel")
    # brute_force.form_factor_quadrature_mesh at the first point (180 s, not rerun): 0.864991 +- 1e-4
    check("1 mm lamp in a 100 m hall", "focused 768 (brute force)", rel_err(ref[0], 0.864991), 3e-4, "rel")


def test_hemicube_loses_a_subpixel_lamp(lamp):
    """Documented limitation, not a refusal: at 5 m the 1 mm lamp is 2e-4 rad across, less than one
    pixel of a 256 hemicube (8e-3 rad), and the hemicube answers 0 (or a whole pixel). auto picks the
    focused view there (test above)."""
    tiny = lamp.transformed(scale=1 / 49)
    got = F(tiny, [0, 0, -5.0], [0, 0, 1.0], "hemicube", 256, exitance_w_m2=None, flux_lm=1000.0)[0]
    ref = F(tiny, [0, 0, -5.0], [0, 0, 1.0], "focused", 128, exitance_w_m2=None, flux_lm=1000.0)[0]
    pixel = hemicube_tables(256)[0].max() * 1000.0 / tiny_area(tiny)
    assert np.isfinite(got)
    check("1 mm lamp in a 100 m hall", "hemicube 256 (sub-pixel)", got - ref, pixel + ref)


def tiny_area(m):
    return float(triangle_geometry(m.corners)[2].sum())


@pytest.mark.parametrize("method", METHODS)
def test_scene_10km_from_the_origin(lamp, lamp_receivers, method):
    """The spiral and its receivers moved by (10, -7, 3) km. The solver recentres on the emitter, so
    the result equals the un-moved scene up to the rounding of the moved vertices: ulp(1e4) = 1.8e-12 m
    on a 4.5 mm tube radius, 4e-10 relative; tolerance 1e-9 (measured <= 6.3e-11; 3e-9 at 1000 km)."""
    pts, nrm = lamp_receivers
    off = np.array([1e4, -7e3, 3e3])
    a = F(lamp, pts, nrm, method, 32)
    b = F(lamp.transformed(offset=off), pts + off, nrm, method, 32)
    check("10 km from the origin", method, rel_err(b, a), 1e-9, "rel")


@pytest.mark.slow
def test_size_ratio_1e6_between_triangles():
    """A 4 cm emitting square of 5 mm triangles at z = 1 and, at z = 0.5, one occluding triangle
    with 5 km edges (1e6 x the smallest) whose straight edge x = 0 hides the square's x > 0 half from
    the receiver at the origin: F = Modest #10 offset rectangle [-0.02, 0] x [-0.02, 0.02] exactly.
    The occluder crosses the side faces' near plane and projects to coordinates ~1e4 x the image.
    hybrid: the shadow edge runs along triangle edges, so its visibility is 0 or 1 per triangle:
    1e-9. hemicube/focused: the square spans 0.02 N top-face pixels (focused: N): aliasing_tol. The
    scene is turned 0.4 rad about the receiver's normal so that no edge is parallel to a pixel row
    (aligned edges err coherently, O(1/k): 4.6 % at N = 1024 unturned)."""
    sq, st = cf.rectangle_mesh(np.array([-0.02, -0.02, 1.0]), np.array([0.04, 0, 0]),
                               np.array([0, 0.04, 0]), np.zeros(3), nx=8, ny=8)
    turn = rotation(0.4, 0, 0)
    em = mesh(sq @ turn.T, st)
    big = 5e3
    occ = mesh(np.array([[0, -big, 0.5], [0, big, 0.5], [big, 0, 0.5]]) @ turn.T, [[0, 1, 2]], name="occluder")
    edges = np.linalg.norm(np.concatenate([em.corners, occ.corners]) - np.roll(np.concatenate(
        [em.corners, occ.corners]), 1, axis=1), axis=2)
    assert edges.max() / edges.min() >= 1e6
    exact = cf.element_to_parallel_rectangle_offset(-0.02, 0.0, -0.02, 0.02, 1.0)
    o, z = np.zeros(3), np.array([0, 0, 1.0])
    row = "size ratio 1e6"
    check(row, "hybrid 64", rel_err(F(em, o, z, "hybrid", 64, occluders=[occ])[0], exact), 1e-9, "rel")
    assert F(em, o, z, "analytic", occluders=[occ])[0] > 1.9 * exact  # analytic sees no occluder
    for method, n, k in [("hemicube", 1024, 0.02 * 1024), ("focused", 128, 0.5 * 128)]:
        got = F(em, o, z, method, n, occluders=[occ])[0]
        check(row, f"{method} {n}", rel_err(got, exact), aliasing_tol(k), "rel")


def test_slivers():
    """The unit square at height 1 triangulated around a point 1e-6 above its lower edge: one
    triangle of aspect ratio 1e6. It is kept (it is not degenerate), and every method gives the
    square's Modest #10 value: analytic and hybrid to 1e-9, the others within aliasing_tol (the
    square spans N/2 top-face pixels). A triangle of aspect 1e13 is dropped as degenerate, reported."""
    eps = 1e-6
    v = np.array([[-.5, -.5, 1], [.5, -.5, 1], [.5, .5, 1], [-.5, .5, 1], [0, -.5 + eps, 1]])
    t = np.array([[0, 4, 1], [0, 3, 4], [4, 3, 2], [4, 2, 1]])  # facing down (-z)
    em, report = solver.mesh_from_arrays(v, t)
    assert not report.changed and len(em.triangles) == 4
    c = em.corners
    e = np.linalg.norm(c - np.roll(c, 1, axis=1), axis=2)
    area = triangle_geometry(c)[2]
    assert (e.max(1) ** 2 / (2 * area)).max() >= 0.99e6  # longest edge / height
    exact = cf.element_to_parallel_rectangle_centred(1, 1, 1)
    o, z = np.zeros(3), np.array([0, 0, 1.0])
    for method in ("analytic", "hybrid"):
        check("slivers (aspect 1e6)", method, rel_err(F(em, o, z, method, 64)[0], exact), 1e-9, "rel")
    for method in ("hemicube", "focused"):
        got = F(em, o, z, method, 64)[0]
        check("slivers (aspect 1e6)", f"{method} 64", rel_err(got, exact), aliasing_tol(32), "rel")
    v2 = v.copy()
    v2[4, 1] = -0.5 + 1e-13
    _, rep2 = solver.mesh_from_arrays(v2, t)
    assert rep2.degenerate_triangles == 1 and "zero-area" in str(rep2)


@pytest.mark.slow
def test_duplicate_vertices_are_harmless(lamp, lamp_receivers):
    """The spiral as a triangle soup (every triangle its own three vertices, 3x the vertices, plus
    unused copies): closed and outward once welded, and every method gives the indexed mesh's
    numbers exactly (the same triangles in the same order)."""
    pts, nrm = lamp_receivers
    v = lamp.corners.reshape(-1, 3)
    soup, report = solver.mesh_from_arrays(np.vstack([v, v[:10]]), np.arange(len(v)).reshape(-1, 3))
    assert report.unreferenced_vertices == 10
    assert solver.is_closed(soup) and solver.orientation(soup) == "outward"
    for method in METHODS:
        a, b = run(lamp, pts, nrm, method, 32), run(soup, pts, nrm, method, 32)
        check("duplicate vertices", method, rel_err(b.irradiance, a.irradiance), 0.0, "rel")
        assert a.decisions.get("emitter_closed") == b.decisions.get("emitter_closed")


def test_duplicate_triangles_do_not_change_the_answer():
    """A triangle given twice is dropped and reported. Regression: before 78548b2 analytic and hybrid
    counted the coincident copy twice, hemicube and focused once (depth tie, one owner per pixel),
    and with flux_lm the doubled area halved the hemicube's E."""
    case = cf.case_rectangle_centred(1, 1, 1.0)
    once = mesh(case.vertices, case.triangles)
    twice = mesh(case.vertices, np.vstack([case.triangles, case.triangles]))
    o, z = np.zeros(3), np.array([0, 0, 1.0])
    for method in ("analytic", "hemicube", "focused", "hybrid"):
        for kw in (dict(exitance_w_m2=1.0), dict(exitance_w_m2=None, flux_lm=100.0)):
            a = F(once, o, z, method, 64, **kw)[0]
            b = F(twice, o, z, method, 64, **kw)[0]
            check("duplicate triangles", f"{method} ({'flux' if kw.get('flux_lm') else 'exitance'})",
                  rel_err(b, a), 1e-9, "rel")
    _, report = solver.mesh_from_arrays(case.vertices, np.vstack([case.triangles, case.triangles]))
    assert getattr(report, "duplicate_triangles", None) == len(case.triangles) and report.changed
    # back to back (opposite winding) is a two-sided sheet: both faces stay
    _, report = solver.mesh_from_arrays(case.vertices, np.vstack([case.triangles, case.triangles[:, ::-1]]))
    assert not report.changed


# ---------------------------------------------------------------------------------------------
# 4. orientation, open and closed meshes
# ---------------------------------------------------------------------------------------------

def flipped(m):
    return solver.Mesh(m.vertices, m.triangles[:, ::-1].copy(), None, m.name)


def test_inverted_lamp_normals_are_detected(lamp):
    open_spiral = tube_mesh(spiral_centreline(), 0.0045, 16, capped=False)
    stick = stick_3u()
    for m, closed in [(lamp, True), (stick, True), (open_spiral, False)]:
        assert solver.is_closed(m) == closed
        assert solver.orientation(m) == "outward"
        assert solver.orientation(flipped(m)) == "inward"
    case = cf.case_rectangle_centred(1, 1, 1.0)
    assert solver.orientation(mesh(case.vertices, case.triangles)) == "undetermined"


def test_inverted_lamp_through_the_api_is_refused(lamp, lamp_receivers):
    """compute_irradiance and compute_escape refuse a closed lamp whose normals point inward (it
    would emit into itself) with a SolverError naming the fix, for every method; the command line
    does the same (next test)."""
    pts, nrm = lamp_receivers
    inv = flipped(lamp)
    for method in METHODS:
        with pytest.raises(solver.SolverError, match="inward"):
            F(inv, pts, nrm, method, 32)
    with pytest.raises(solver.SolverError, match="inward"):
        solver.compute_escape(inv, method="hemicube", resolution=16, max_samples=20)


@pytest.mark.slow
def test_cli_refuses_an_inverted_lamp(lamp, tmp_path):
    """python -m solver irradiance / escape with the inverted spiral: exit 2, one line naming the fix,
    no output written."""
    from solver.formats.meshio import write_obj
    write_obj(tmp_path / "inv.obj", flipped(lamp))
    (tmp_path / "pts.csv").write_text("x,y,z,nx,ny,nz\n0,0,-0.5,0,0,1\n")
    before = sorted(os.listdir(tmp_path))
    irradiance = ["irradiance", "--emitter", "inv.obj", "--flux-lm", "900", "--receivers", "pts.csv",
                  "--out", "out.csv", "--workers", "1"]
    for args in (irradiance, ["escape", "--emitter", "inv.obj", "--max-samples", "10"]):
        proc = subprocess.run([sys.executable, "-m", "solver", *args], cwd=tmp_path, capture_output=True,
                              text=True, timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)})
        assert proc.returncode == 2, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error:") and "inward" in lines[0]
        assert "--flip-normals" in lines[0] and "Traceback" not in proc.stderr
        assert sorted(os.listdir(tmp_path)) == before


def test_open_and_closed_tubes():
    """A straight tube with and without end caps, receivers beside its middle (the caps face away
    from them): the open tube's back faces are blockers, the closed tube's are culled, and both give
    analytic's exact value (convex: nothing hidden) within the lamp aliasing bound. Receivers on the
    axis inside the open tube, or beyond its open end looking in, see only back faces: exactly 0."""
    rot = GENERIC
    p0, p1 = np.array([0, 0, -0.05]) @ rot.T, np.array([0, 0, 0.05]) @ rot.T
    side = np.array([0.03, 0.01, 0.0]) @ rot.T
    pts = np.array([side, 2 * side])
    nrm = -pts / np.linalg.norm(pts, axis=1)[:, None]
    axis_pts = np.array([[0, 0, 0.0], [0, 0, 0.08] @ rot.T])
    axis_nrm = np.array([[1, 0, 0.0], [0, 0, -1.0] @ rot.T])
    closed = mesh(*cf.cylinder_mesh(p0, p1, 0.006, 32, 8, capped=True))
    opened = mesh(*cf.cylinder_mesh(p0, p1, 0.006, 32, 8, capped=False))
    assert solver.is_closed(closed) and not solver.is_closed(opened)
    exact = run(closed, pts, nrm, "analytic")
    cen = triangle_geometry(closed.corners)[0]
    for em in (closed, opened):
        for method in ("hemicube", "focused", "hybrid"):
            got = F(em, pts, nrm, method, 128)
            for i in range(len(pts)):
                tol = lamp_alias_tol(exact.matrix[i], cen, pts[i], hemicube_res(method, 128), 0.012)
                check("open and closed meshes", f"{method} 128", got[i] - exact.irradiance[i], tol + 1e-12)
    for method in METHODS:
        check("open and closed meshes", f"{method}: inside the open tube",
              np.abs(F(opened, axis_pts, axis_nrm, method, 32)).max(), 0.0)


# ---------------------------------------------------------------------------------------------
# 5. resolution, flux, float32
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("method", PROJECTED)
def test_minimum_resolution(method):
    """N = 8 (focused, hybrid: their fallback hemicube is 16) on a unit square at height 0.5, rotated
    30 deg, which fills the top face and reaches into the side faces: within aliasing_tol(N/2) of
    the exact value (conservative: it is about N pixels across); paper (biased) within [0, 1]."""
    v, t = cf.rectangle_mesh(np.array([-0.5, -0.5, 0.5]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]),
                             np.zeros(3))
    v = v @ rotation(np.radians(30), 0, 0).T
    em = mesh(v, t)
    o, z = np.zeros(3), np.array([0, 0, 1.0])
    exact = F(em, o, z, "analytic")[0]
    r = run(em, o, z, method, 8)
    assert r.resolution == 8
    if method == "paper":
        assert 0 <= r.irradiance[0] <= 1
        check("resolution 8", method, rel_err(r.irradiance[0], exact), 1.0, "rel")
    else:
        check("resolution 8", f"{method} 8", rel_err(r.irradiance[0], exact), aliasing_tol(4), "rel")


@pytest.mark.parametrize("bad", [0, 7, 4097, 10 ** 9, -8])
@pytest.mark.parametrize("method", PROJECTED)
def test_resolution_out_of_range_is_refused(method, bad):
    case = cf.case_rectangle_centred(1, 1, 1.0)
    with pytest.raises(solver.SolverError, match="outside the supported range 8..4096"):
        solver.compute_irradiance(mesh(case.vertices, case.triangles), [[0, 0, 0.0]], [[0, 0, 1.0]],
                                  exitance_w_m2=1.0, method=method, resolution=bad)


@pytest.mark.slow
def test_maximum_resolution_memory():
    """N = 4096 for one receiver under a 0.2 m square at 1 m (about 410 x 410 top-face pixels).
    Measured with tracemalloc: the peak (0.57 GiB) is the delta form factor tables (4097^2 corner
    factors, transient; the tables and their flat copy, 0.2 GB each, stay in views' module caches,
    which this test empties before and after); bound 1.5 GiB. The answer is exact to
    aliasing_tol(0.1 N) (rotated 20 deg)."""
    from solver.formfactors import views
    v, t = cf.rectangle_mesh(np.array([-0.1, -0.1, 1.0]), np.array([0.2, 0, 0]), np.array([0, 0.2, 0]),
                             np.zeros(3))
    em = mesh(v @ rotation(np.radians(20), 0, 0).T, t)
    o, z = np.zeros(3), np.array([0, 0, 1.0])
    exact = F(em, o, z, "analytic")[0]
    caches = [getattr(views, name, {}) for name in ("_TABLES", "_FLAT")]
    for cache in caches:
        cache.pop(4096, None)
    tracemalloc.start()
    try:
        got = F(em, o, z, "hemicube", 4096)[0]
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
        for cache in caches:
            cache.pop(4096, None)
    check("resolution 4096", "hemicube: tracemalloc peak (GiB)", peak / 2 ** 30, 1.5, "GiB")
    check("resolution 4096", "hemicube 4096", rel_err(got, exact), aliasing_tol(0.1 * 4096), "rel")


@pytest.mark.slow
def test_maximum_resolution_with_a_view_filling_emitter():
    """N = 4096, one receiver 1 cm under a 2 m square (it fills the hemicube): must run in 2.5 GB of
    address space (the tables need 0.72 GB; CANDIDATE_BUDGET promises ~150 MB of temporaries). Run in
    a subprocess with RLIMIT_AS so that a failure is a quick MemoryError, not a swapping machine.
    The outline lies below elevation sqrt(2) c / 1 = 0.0141, in the first 30 side rows: error <= their
    weight. Regression: before 78548b2 a view was never split, and the two triangles expanded 33.5M
    candidate pixels of the top face at once (3 GB for one (12, 33.5M) float64 gather alone):
    MemoryError under this cap, swapping without it."""
    code = textwrap.dedent("""
        import resource, sys
        lim = int(2.5 * 2 ** 30)
        resource.setrlimit(resource.RLIMIT_AS, (lim, lim))
        import numpy as np, solver
        v = np.array([[-1, -1, 1e-2], [1, -1, 1e-2], [1, 1, 1e-2], [-1, 1, 1e-2]])
        m = solver.mesh_from_arrays(v, np.array([[0, 2, 1], [0, 3, 2]]))[0]
        r = solver.compute_irradiance(m, [[0, 0, 0.0]], [[0, 0, 1.0]], exitance_w_m2=1.0,
                                      method="hemicube", resolution=4096)
        print(repr(float(r.irradiance[0])), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)
    """)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr.strip().splitlines()[-1:]
    value, maxrss = (float(x) for x in proc.stdout.split())
    exact = cf.element_to_parallel_rectangle_centred(2, 2, 1e-2)
    check("resolution 4096", "hemicube, view-filling emitter: max RSS (GiB)", maxrss / 2 ** 30, 2.5, "GiB")
    check("resolution 4096", "hemicube 4096, view-filling emitter", value - exact,
          rows_weight(4096, int(np.ceil(np.sqrt(2) * 1e-2 * 2048))))


@pytest.mark.slow
@pytest.mark.parametrize("unit", ["flux_lm", "flux_w"])
def test_flux_range_is_linear(lamp, lamp_receivers, unit):
    """Flux 1e-6 to 1e9: E is flux x (F / area), finite, linear to 1e-12 for every method."""
    pts, nrm = lamp_receivers
    for method in ("analytic", "hemicube", "focused"):
        base = F(lamp, pts, nrm, method, 32, exitance_w_m2=None, **{unit: 1.0})
        for flux in (1e-6, 1e9):
            e = F(lamp, pts, nrm, method, 32, exitance_w_m2=None, **{unit: flux})
            check(f"flux 1e-6 to 1e9 ({unit})", method, rel_err(e, flux * base), 1e-12, "rel")


@pytest.mark.slow
def test_float32_input(lamp, lamp_receivers):
    """float32 vertices, int32 triangles, float32 receivers and a float32 flux are accepted and
    computed in float64: bit for bit the result of the float64 arrays holding the same values."""
    pts, nrm = lamp_receivers
    m32, rep = solver.mesh_from_arrays(lamp.vertices.astype(np.float32), lamp.triangles.astype(np.int32))
    assert m32.vertices.dtype == np.float64 and m32.triangles.dtype == np.int64 and not rep.changed
    m64 = mesh(lamp.vertices.astype(np.float32).astype(np.float64), lamp.triangles)
    for method in METHODS:
        a = solver.compute_irradiance(m32, pts.astype(np.float32), nrm.astype(np.float32),
                                      flux_lm=np.float32(900.0), method=method, resolution=32)
        b = solver.compute_irradiance(m64, pts.astype(np.float32).astype(np.float64),
                                      nrm.astype(np.float32).astype(np.float64), flux_lm=900.0,
                                      method=method, resolution=32)
        assert a.irradiance.dtype == np.float64
        check("float32 input", method, rel_err(a.irradiance, b.irradiance), 0.0, "rel")


@pytest.mark.slow
def test_float32_far_from_the_origin(lamp, lamp_receivers):
    """float32 can hold a position 10 km from the origin only to ulp(1e4) = 0.98 mm: the 49 mm spiral
    arrives as a lattice-snapped copy of itself and a 1 mm lamp cannot be represented at all. The
    solver computes with what it was given (float64 from there on): finite, equal to the float64 run
    of the rounded coordinates; the deviation from the true lamp is the input's, measured here
    (analytic: 2.5e-5 at 100 m, 2e-2 at 10 km) and stated in docs/stability.md."""
    pts, nrm = lamp_receivers
    exact = F(lamp, pts, nrm, "analytic")
    dev = {}
    for off_km in (0.1, 10.0):
        off = np.array([off_km * 1e3, -0.7 * off_km * 1e3, 0.3 * off_km * 1e3])
        m32 = mesh((lamp.vertices + off).astype(np.float32), lamp.triangles)
        got = F(m32, pts + off, nrm, "analytic")
        dev[off_km] = rel_err(got, exact)
        for method in ("hemicube", "focused"):
            F(m32, pts + off, nrm, method, 32)
    check("float32 at 100 m", "analytic vs true lamp", dev[0.1], 1e-3, "rel")
    check("float32 at 10 km", "analytic vs true lamp", dev[10.0], 0.1, "rel")
    tiny = lamp.transformed(scale=1 / 49, offset=(1e4, 0, 0))
    m, rep = solver.mesh_from_arrays(tiny.vertices.astype(np.float32), tiny.triangles)
    assert rep.degenerate_triangles > 0  # snapped flat, dropped and reported
    F(m, pts / 49 + [1e4, 0, 0], nrm, "focused", 32)
