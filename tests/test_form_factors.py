"""Form factors of every method against closed forms (Howell's catalogue; Modest App. D) and against each other.

Tolerances, and where they come from:
- analytic: 1e-9 relative. Lambert's formula is exact for polygons; curved emitters (disk, sphere,
  tube) are polygons whose error falls as c2/m^2 + c4/m^4 in the number of sides m, and Richardson
  extrapolation (4 F(2m) - F(m)) / 3 removes the 1/m^2 term (measured residual <= 3e-12).
- hemicube / focused: aliasing along the emitter's outline. Each boundary pixel is covered by a
  fraction that is off by a uniform error in [-1/2, 1/2] of its weight, so an emitter k pixels across
  (about 4k boundary pixels, k^2 pixels in all) has a relative error with standard deviation
  sqrt(4k / 12) / k^2 = 0.58 k^-1.5. We allow 4 sigma (plus 1e-9 for the exact cases).
"""
from __future__ import annotations

import numpy as np
import pytest

from references import closed_forms as cf
import solver
from solver.formfactors.analytic import point_triangle_form_factors
from solver.formfactors.views import hemicube_tables

REL = 1e-9  # against the closed-form functions (references/closed_forms.py)
TABLE = 6e-11  # against the catalogue's printed values (EES examples): half a unit in their 10th decimal, plus rounding


def F_analytic(point, normal, corners):
    return point_triangle_form_factors(np.atleast_2d(point), np.atleast_2d(normal), corners)[0].sum()


def mesh(vertices, triangles):
    return solver.mesh_from_arrays(np.asarray(vertices, float), np.asarray(triangles))[0]


def F_method(method, point, normal, vertices, triangles, resolution=None, occluders=()):
    r = solver.compute_irradiance(mesh(vertices, triangles), np.atleast_2d(point), np.atleast_2d(normal),
                                  exitance_w_m2=1.0, method=method, resolution=resolution,
                                  occluders=occluders)
    return float(r.irradiance[0])


def aliasing_tol(k_pixels: float) -> float:
    """4 sigma of the outline aliasing error for an emitter k pixels across (module docstring)."""
    return 4 * 0.58 * k_pixels ** -1.5 + REL


# ---------------------------------------------------------------------------------------------
# analytic: exact polygons
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("a,b,c,F", [(1, 1, 1, 0.1385316060), (2, 1, 1, 0.1673750099), (1, 1, 2, 0.0598641176),
                                     (3, 2, 1, 0.2175752061)])
def test_parallel_rectangle_corner(a, b, c, F):
    case = cf.case_rectangle_corner(a, b, c)
    got = F_analytic(case.point, case.normal, case.vertices[case.triangles])
    assert got == pytest.approx(cf.element_to_parallel_rectangle_corner(a, b, c), rel=REL)
    assert got == pytest.approx(F, abs=TABLE)


@pytest.mark.parametrize("a,b,c,F", [(1, 1, 1, 0.2394564705), (2, 2, 1, 0.5541264240), (4, 4, 3, 0.3576847466),
                                     (1, 2, 0.5, 0.6695000397)])
def test_parallel_rectangle_centred(a, b, c, F):
    case = cf.case_rectangle_centred(a, b, c, nx=3, ny=2)
    got = F_analytic(case.point, case.normal, case.vertices[case.triangles])
    assert got == pytest.approx(cf.element_to_parallel_rectangle_centred(a, b, c), rel=REL)
    assert got == pytest.approx(F, abs=TABLE)


@pytest.mark.parametrize("a,b,c,F", [(1, 1, 1, 0.0557341970), (2, 1, 1, 0.0950679412), (1, 2, 1, 0.0686972989),
                                     (1, 1, 0.5, 0.1242689099), (3, 1, 2, 0.0499067888)])
def test_perpendicular_rectangle(a, b, c, F):
    case = cf.case_perpendicular_rectangle(a, b, c)
    got = F_analytic(case.point, case.normal, case.vertices[case.triangles])
    assert got == pytest.approx(cf.element_to_perpendicular_rectangle(a, b, c), rel=REL)
    assert got == pytest.approx(F, abs=TABLE)


@pytest.mark.parametrize("a,b,c,phi,F", [(1, 1, 1, 30, 0.1759230649), (1, 1, 1, 60, 0.1059760167),
                                         (1, 1, 1, 120, 0.0235541231), (1, 2, 1, 150, 0.0076126802),
                                         (2, 1, 0.5, 45, 0.3625923702)])
def test_tilted_rectangle(a, b, c, phi, F):
    case = cf.case_tilted_rectangle(a, b, c, np.radians(phi))
    got = F_analytic(case.point, case.normal, case.vertices[case.triangles])
    assert got == pytest.approx(cf.element_to_tilted_rectangle(a, b, c, np.radians(phi)), rel=REL)
    assert got == pytest.approx(F, abs=TABLE)


@pytest.mark.parametrize("name", ["C1", "C2", "C3"])
def test_horizon_clipping(name):
    case = cf.case_horizon(name)
    got = F_analytic(case.point, case.normal, case.vertices[case.triangles])
    assert got == pytest.approx(case.exact, rel=1e-9, abs=1e-15)


def test_one_sided_emitter_behind():
    """A triangle seen from its back emits nothing toward the receiver."""
    case = cf.case_rectangle_centred(1, 1, 1)
    flipped = case.vertices[case.triangles][:, ::-1]
    assert F_analytic(case.point, case.normal, flipped) == 0.0


# ---------------------------------------------------------------------------------------------
# analytic: curved emitters, Richardson-extrapolated in the number of sides
# ---------------------------------------------------------------------------------------------

def ring_fan(centre, normal, radius, m, facing):
    """Inscribed regular m-gon of a circle as a triangle fan, front side toward `facing`."""
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    u = np.cross(normal, [1.0, 0, 0] if abs(normal[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    w = np.cross(normal, u)
    t = np.linspace(0, 2 * np.pi, m, endpoint=False)
    ring = centre + radius * (np.cos(t)[:, None] * u + np.sin(t)[:, None] * w)
    tri = np.stack([np.full(m, m), np.arange(m), (np.arange(m) + 1) % m], 1)
    v = np.vstack([ring, centre])
    c = v[tri]
    nrm = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    if np.dot(nrm[0], np.asarray(facing) - centre) < 0:
        c = c[:, ::-1]
    return c


def richardson(fn, m=1024):
    return (4 * fn(2 * m) - fn(m)) / 3


@pytest.mark.parametrize("h,r,a,F", [(1, 1, 0, 0.5), (2, 1, 0, 0.2), (1, 2, 0, 0.8), (3, 0.5, 0, 0.027027027),
                                     (1, 1, 0.5, 0.4379826327), (1, 1, 1.0, 0.2763932023),
                                     (1, 1, 2.0, 0.0527864045), (2, 1, 1.5, 0.1022841400)])
def test_disk(h, r, a, F):
    p, n = np.zeros(3), np.array([0, 0, 1.0])
    got = richardson(lambda m: F_analytic(p, n, ring_fan(np.array([a, 0, h]), n, r, m, p)))
    exact = cf.element_to_parallel_disk_offset(h, r, a) if a else cf.element_to_coaxial_disk(h, r)
    assert got == pytest.approx(exact, rel=REL)
    assert got == pytest.approx(F, abs=TABLE)


@pytest.mark.parametrize("H,L,F", [(2, 0, 0.25), (3, 0, 1 / 9), (0.5, 2, 0.0626439828), (0, 2, 0.0288344428),
                                   (-0.5, 2, 0.0055767769), (0.5, 1.5, 0.1410435112), (-0.9, 1.2, 0.000474075)])
def test_sphere_via_silhouette(H, L, F):
    """A sphere subtends the same cone of directions as its silhouette disk (the circle where the
    tangent cone touches it), so F(sphere) = F(that disk), horizon clipping included."""
    p, n = np.zeros(3), np.array([0, 0, 1.0])
    c = np.array([L, 0, H])  # r = 1
    d = np.linalg.norm(c)
    centre = c * (1 - 1 / d ** 2)
    rad = np.sqrt(d ** 2 - 1) / d
    got = richardson(lambda m: F_analytic(p, n, ring_fan(centre, c, rad, m, p)))
    assert got == pytest.approx(cf.element_to_sphere(H, L), rel=REL)
    assert got == pytest.approx(F, abs=TABLE, rel=1e-6)  # the table prints 7-10 digits


@pytest.mark.parametrize("h,l,F", [(2, 1, 0.1946823495), (2, 2, 0.2361174307), (2, 4, 0.2477420814),
                                   (1.5, 2, 0.3296819878), (5, 10, 0.0974354508), (3, 0.5, 0.0477240404)])
def test_tube_end_plane(h, l, F):
    """Modest #15: element in the plane of one end of a tube, normal toward the axis."""
    p, n = np.array([h, 0, 0.0]), np.array([-1.0, 0, 0])
    got = richardson(lambda m: F_analytic(p, n, cf.visible_tube_arc(h, 0.0, l, 1.0, m)), m=512)
    assert got == pytest.approx(cf.element_to_cylinder_end_plane(h, l, 1.0), rel=REL)
    assert got == pytest.approx(F, abs=TABLE)


def test_tube_middle_cfl():
    """The CFL tube of Modest App. D #15 (finite cylinder to an element): d = 12 mm, l = 100 mm, facing its middle from 0.25 m."""
    p, n = np.array([0.25, 0, 0.0]), np.array([-1.0, 0, 0])
    got = richardson(lambda m: F_analytic(p, n, cf.visible_tube_arc(0.25, -0.05, 0.05, 0.006, m)), m=512)
    assert got == pytest.approx(cf.element_to_cylinder_middle(0.25, 0.1, 0.006), rel=REL)
    assert got == pytest.approx(6.063e-3, rel=1e-3)


# ---------------------------------------------------------------------------------------------
# hemicube: exact delta form factors
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("n", [8, 16, 64, 256, 1024])
def test_hemicube_tables_sum_to_one(n):
    top, side = hemicube_tables(n)
    assert top.sum() == pytest.approx(0.5541264240, rel=1e-9)  # Modest App. D #10 (element to parallel rectangle), centred 2x2 at c=1
    assert 4 * side.sum() == pytest.approx(0.4458735760, rel=1e-9)
    assert top.sum() + 4 * side.sum() == pytest.approx(1.0, abs=1e-12)
    assert (top > 0).all() and (side > 0).all()


def test_hemicube_delta_matches_midpoint_rule():
    """The exact pixel integrals approach the textbook midpoint formula dA / (pi (x^2+y^2+1)^2)."""
    n = 512
    top, side = hemicube_tables(n)
    c = -1 + (np.arange(n) + 0.5) * 2 / n
    x, y = np.meshgrid(c, c)
    mid_top = (2 / n) ** 2 / (np.pi * (x * x + y * y + 1) ** 2)
    assert np.abs(top / mid_top - 1).max() < 2e-5
    z = (np.arange(n // 2) + 0.5) * 2 / n
    xs, zs = np.meshgrid(c, z)
    mid_side = zs * (2 / n) ** 2 / (np.pi * (xs * xs + zs * zs + 1) ** 2)
    assert np.abs(side / mid_side - 1).max() < 2e-3  # the first row above the horizon is the worst


# ---------------------------------------------------------------------------------------------
# hemicube and focused against closed forms
# ---------------------------------------------------------------------------------------------

def rotated_square(side, centre, angle):
    """A square of the given side at height centre[2], rotated about z, facing down (-z)."""
    c, s = np.cos(angle), np.sin(angle)
    h = side / 2
    pts = np.array([[-h, -h], [-h, h], [h, h], [h, -h]]) @ np.array([[c, s], [-s, c]])
    v = np.column_stack([pts + centre[:2], np.full(4, centre[2])])
    return v, np.array([[0, 1, 2], [0, 2, 3]])


@pytest.mark.parametrize("method", ["hemicube", "focused", "hybrid"])
@pytest.mark.parametrize("n", [32, 64, 128, 256])
def test_square_aligned_exact(method, n):
    """A unit square at height 1 with its edges on pixel lines of the top face: no aliasing, so the
    exact pixel integrals give the closed form to rounding."""
    v, t = rotated_square(1.0, [0, 0, 1.0], 0.0)
    got = F_method(method, [0, 0, 0], [0, 0, 1], v, t, resolution=n)
    assert got == pytest.approx(0.2394564705, rel=1e-9)


@pytest.mark.parametrize("n", [64, 128, 256])
def test_hemicube_rotated_square(n):
    """A unit square rotated 30 deg, centre (0.3, 0.2, 1). Exact by
    Lambert; the square spans about n/2 top-face pixels."""
    v, t = rotated_square(1.0, [0.3, 0.2, 1.0], np.radians(30))
    exact = F_analytic([0, 0, 0], [0, 0, 1], v[t])
    assert exact == pytest.approx(0.20647853, rel=1e-7)
    got = F_method("hemicube", [0, 0, 0], [0, 0, 1], v, t, resolution=n)
    assert got == pytest.approx(exact, rel=aliasing_tol(n / 2))


@pytest.mark.parametrize("n", [64, 256, 1024])
def test_hemicube_wall_side_faces(n):
    """A vertical 1 x 1 wall at x = 1.5, z in [0, 1], seen on the side
    faces (exact 0.03076132 = Modest #11 by superposition). It spans about n/6 pixels in height."""
    v = np.array([[1.5, -0.5, 0], [1.5, 0.5, 0], [1.5, 0.5, 1], [1.5, -0.5, 1]])
    t = np.array([[0, 2, 1], [0, 3, 2]])  # front toward -x
    exact = F_analytic([0, 0, 0], [0, 0, 1], v[t])
    assert exact == pytest.approx(0.03076132, rel=1e-6)
    got = F_method("hemicube", [0, 0, 0], [0, 0, 1], v, t, resolution=n)
    assert got == pytest.approx(exact, rel=aliasing_tol(n / 6))


@pytest.mark.parametrize("method", ["hemicube", "focused", "hybrid"])
@pytest.mark.parametrize("H,L", [(3.0, 0.0), (2.0, 2.0), (0.5, 2.0), (-0.5, 2.0)])
def test_sphere_mesh(method, H, L):
    """An icosphere (5120 triangles, convex, so analytic is exact for it) at (L, 0, H), r = 1,
    including spheres crossing the horizon. Reference: analytic on the same mesh, which also
    matches Modest #19 to the mesh's own polygon error (up to 0.3 % at this size, checked to 1e-2)."""
    v, t = cf.sphere_mesh(np.array([L, 0, H]), 1.0, subdivisions=4)
    p, n = np.zeros(3), np.array([0, 0, 1.0])
    exact = F_analytic(p, n, v[t])
    assert exact == pytest.approx(cf.element_to_sphere(H, L), rel=1e-2)
    res = 128
    got = F_method(method, p, n, v, t, resolution=res)
    # the sphere spans 2 asin(1/d) of the view: on the hemicube top face about res * tan(asin(1/d)) px
    d = np.hypot(H, L)
    k = res * np.tan(np.arcsin(1 / d)) if method == "hemicube" or d < 1.5 else res
    assert got == pytest.approx(exact, rel=aliasing_tol(k / 2) + 1e-3 * (H < 1))


@pytest.mark.parametrize("method,n", [("focused", 32), ("focused", 64), ("focused", 128), ("hybrid", 64)])
def test_focused_small_far_lamp(method, n):
    """The 'nearby small emitter' problem of the hemicube (Baum, Rushmeier & Winget 1989): a tube 12 mm x 100 mm seen from
    1 m spans less than one hemicube pixel at N = 64 and vanishes; the focused view puts it across
    the whole image. Reference: analytic on the same (convex, capped) mesh."""
    v, t = cf.cylinder_mesh(np.array([0, -0.05, 1.0]), np.array([0, 0.05, 1.0]), 0.006, segments=32,
                            length_segments=4, capped=True)
    p, nn = np.zeros(3), np.array([0, 0, 1.0])
    exact = F_analytic(p, nn, v[t])
    assert exact == pytest.approx(3.831e-4, rel=5e-3)  # Modest App. D #15 (ideal tube, D = 1 m)
    got = F_method(method, p, nn, v, t, resolution=n)
    # the tube is 12/100 as wide as long: k = 0.12 n pixels across its short side
    assert got == pytest.approx(exact, rel=aliasing_tol(0.12 * n))
    hemi = F_method("hemicube", p, nn, v, t, resolution=64)
    assert abs(hemi / exact - 1) > 5 * abs(got / exact - 1)  # the hemicube at N=64 is far worse


@pytest.mark.slow
def test_convergence_with_resolution():
    """Mean |error| over random squares falls as N grows, for hemicube and focused."""
    rng = np.random.default_rng(1)
    cases = [rotated_square(0.3, [rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), 1.0], rng.uniform(0, np.pi))
             for _ in range(12)]
    p, n = np.zeros(3), np.array([0, 0, 1.0])
    exact = np.array([F_analytic(p, n, v[t]) for v, t in cases])
    for method, ladder in [("hemicube", [32, 128, 512]), ("focused", [16, 64, 256])]:
        errs = [np.mean([abs(F_method(method, p, n, v, t, resolution=N) / e - 1) for (v, t), e in zip(cases, exact)])
                for N in ladder]
        assert errs[0] > errs[1] > errs[2], (method, errs)
        assert errs[2] < 0.25 * errs[0], (method, errs)


# ---------------------------------------------------------------------------------------------
# self-shadowing
# ---------------------------------------------------------------------------------------------

def test_self_shadowing_two_layers():
    """One open emitter mesh of two layers: a 2 x 2 square at height 2 emitting down, and a 0.5 x 0.5
    square at height 1 that faces up (emits away from the receiver) and hides part of the big one.
    Exact: F = F_centred(2, 2, 2) - F_centred(0.5, 0.5, 1) (the small square's shadow on the big
    one is the square of side 1, which subtends the same factor). analytic ignores the occlusion."""
    big, tb = rotated_square(2.0, [0, 0, 2.0], 0.0)
    small = np.array([[-.25, -.25, 1], [.25, -.25, 1], [.25, .25, 1], [-.25, .25, 1]])  # faces +z
    v = np.vstack([big, small])
    t = np.vstack([tb, np.array([[0, 1, 2], [0, 2, 3]]) + 4])
    exact = cf.element_to_parallel_rectangle_centred(2, 2, 2) - cf.element_to_parallel_rectangle_centred(0.5, 0.5, 1)
    p, n = np.zeros(3), np.array([0, 0, 1.0])
    assert F_method("analytic", p, n, v, t) == pytest.approx(cf.element_to_parallel_rectangle_centred(2, 2, 2))
    assert F_method("analytic", p, n, v, t) > 1.4 * exact  # clearly wrong: the lamp hides part of itself
    for method in ("hemicube", "focused"):
        assert F_method(method, p, n, v, t, resolution=128) == pytest.approx(exact, rel=1e-9)  # pixel-aligned
    assert F_method("hybrid", p, n, v, t, resolution=128) == pytest.approx(exact, rel=aliasing_tol(64))
    assert F_method("auto", p, n, v, t) == pytest.approx(exact, rel=aliasing_tol(32))


def test_occluder_mesh_blocks():
    """A separate occluder mesh hides part of a unit square (closed form by superposition)."""
    case = cf.case_occluded_square()
    em = case.emit_mask
    tri_e, tri_o = case.triangles[em], case.triangles[~em]
    occ = mesh(case.vertices, tri_o)
    for method, res in [("hemicube", 256), ("focused", 256), ("hybrid", 128)]:
        r = solver.compute_irradiance(mesh(case.vertices, tri_e), case.point[None], case.normal[None],
                                      exitance_w_m2=1.0, method=method, resolution=res, occluders=[occ])
        assert r.irradiance[0] == pytest.approx(case.exact, rel=aliasing_tol(res / 4)), method
    r = solver.compute_irradiance(mesh(case.vertices, tri_e), case.point[None], case.normal[None],
                                  exitance_w_m2=1.0, occluders=[occ])
    assert r.method == "focused" and "occluders" in r.decisions["visibility"]


@pytest.mark.slow
def test_spiral_self_shadowing_against_brute_force():
    """The bundled spiral CFL seen from three desk points: focused and hemicube agree with an
    independent ray-traced quadrature (references/brute_force.py, its own stated error), while the
    unoccluded analytic value is about twice too high."""
    from references import brute_force as bf
    from solver.core.lamps import spiral_cfl
    lamp = spiral_cfl()
    pts = np.array([[0.0, 0.0, -0.5], [0.3, 0.1, -0.5], [0.0, 0.2, -0.05]])
    nrm = np.tile([0, 0, 1.0], (3, 1))
    focused = solver.compute_irradiance(lamp, pts, nrm, exitance_w_m2=1.0, method="focused", resolution=128)
    analytic = solver.compute_irradiance(lamp, pts, nrm, exitance_w_m2=1.0, method="analytic")
    for i in range(3):
        ref = bf.form_factor_quadrature_mesh(pts[i], nrm[i], lamp.vertices, lamp.triangles)
        value, err = ref.value, ref.stderr
        assert focused.irradiance[i] == pytest.approx(value, rel=aliasing_tol(0.2 * 128) + 3 * err / value)
        assert analytic.irradiance[i] > 1.3 * value


# ---------------------------------------------------------------------------------------------
# the paper's literal rule and its bias
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("n", [32, 128])
def test_paper_rule_is_the_pixel_ratio(n):
    """Covered pixels / (N^2 + 4 N^2/2): the unit square at height 1 covers the middle (N/2)^2 top
    pixels, so the paper gives exactly 1/12 = 0.0833 where the true factor is 0.2395 (-65 %)."""
    v, t = rotated_square(1.0, [0, 0, 1.0], 0.0)
    got = F_method("paper", [0, 0, 0], [0, 0, 1], v, t, resolution=n)
    assert got == pytest.approx(1 / 12, rel=1e-12)
    assert got / 0.2394564705 - 1 == pytest.approx(-0.652, abs=1e-3)


def test_paper_rule_bias_at_the_zenith():
    """A small lamp at the zenith covers k pixels of weight (2/N)^2 / pi each; the paper counts them
    as 1 / (3 N^2): the ratio is pi / 12 = 0.2618 times the mean of (1 + x^2 + y^2)^2 over the lamp,
    which is 1 + 3e-4 for this square of 16 x 16 pixels at N = 1024 (half-width 1/64)."""
    n = 1024
    v, t = rotated_square(2 * 16 / n, [0, 0, 1.0], 0.0)
    p, nn = [0, 0, 0], [0, 0, 1]
    ratio = F_method("paper", p, nn, v, t, resolution=n) / F_analytic(p, nn, v[t])
    assert ratio == pytest.approx(np.pi / 12, rel=1e-3)
