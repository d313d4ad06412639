"""Tests of the independent references: closed forms (references/closed_forms.py) against published values
(Howell's catalogue, Modest's Radiative Heat Transfer App. D, the EES library's worked examples), their limits and reciprocity, the test geometries, and the
brute-force integrators (references/brute_force.py) against the closed forms.

Tolerance for table values: HALF A UNIT IN THE LAST PRINTED DIGIT of each table entry (values are kept
as the printed strings and the tolerance is derived from them), i.e. abs 5e-11 for the 10-decimal
entries, 5e-8 for 7-decimal ones, and 5e-5 x 10^e for the 4-significant-digit CFL table. That is the
tightest test the printed precision allows (it is tighter than 1e-9 relative for every entry of size
< 0.05 and equal to it around 0.05; for values near 1 it is 5e-11, i.e. 5e-11 relative).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from references import brute_force as bf  # noqa: E402
from references import closed_forms as cf  # noqa: E402

D = math.radians


def printed_tol(s: str) -> float:
    """Half a unit in the last printed digit of the decimal string s ('0.1385316060', '1.019e-1')."""
    mant, _, exp = s.lower().partition("e")
    dec = len(mant.split(".")[1]) if "." in mant else 0
    return 0.5 * 10.0 ** (-dec) * 10.0 ** (int(exp) if exp else 0) * (1 + 1e-9)


def check(value, printed: str):
    v = float(value)
    assert abs(v - float(printed)) <= printed_tol(printed), (v, printed, v - float(printed))


# ----------------------------------------------------------------------------------------------------
# Published values (Howell catalogue entries via the EES library's worked examples; Modest App. D)
# ----------------------------------------------------------------------------------------------------

DISK = [  # §1.1: h, r, a, F
    (1, 1, 0, "0.5"), (2, 1, 0, "0.2"), (1, 2, 0, "0.8"), (3, 0.5, 0, "0.027027027"),
    (1, 1, 0.5, "0.4379826327"), (1, 1, 1.0, "0.2763932023"), (1, 1, 2.0, "0.0527864045"),
    (2, 1, 1.5, "0.1022841400"),
]


@pytest.mark.parametrize("h,r,a,F", DISK)
def test_disk_table(h, r, a, F):
    check(cf.element_to_parallel_disk_offset(h, r, a), F)
    if a == 0:
        check(cf.element_to_coaxial_disk(h, r), F)
    if a == 1.0:
        assert abs(float(cf.element_to_parallel_disk_offset(h, r, a)) - (1 - 1 / math.sqrt(5)) / 2) < 1e-15


RECT = [  # §1.2
    ("corner", 1, 1, 1, "0.1385316060"), ("corner", 2, 1, 1, "0.1673750099"),
    ("corner", 1, 1, 2, "0.0598641176"), ("corner", 3, 2, 1, "0.2175752061"),
    ("centred", 1, 1, 1, "0.2394564705"), ("centred", 2, 2, 1, "0.5541264240"),
    ("centred", 4, 4, 3, "0.3576847466"), ("centred", 1, 2, 0.5, "0.6695000397"),
]


@pytest.mark.parametrize("kind,a,b,c,F", RECT)
def test_parallel_rectangle_table(kind, a, b, c, F):
    if kind == "corner":
        check(cf.element_to_parallel_rectangle_corner(a, b, c), F)
        check(cf.element_to_parallel_rectangle_offset(0, a, 0, b, c), F)
        check(cf.element_to_parallel_rectangle_offset(-a, 0, -b, 0, c), F)
    else:
        check(cf.element_to_parallel_rectangle_centred(a, b, c), F)
        check(cf.element_to_parallel_rectangle_offset(-a / 2, a / 2, -b / 2, b / 2, c), F)


TILTED = [  # §1.3: a, b, c, phi (deg), F
    (1, 1, 1, 90, "0.0557341970"), (2, 1, 1, 90, "0.0950679412"), (1, 2, 1, 90, "0.0686972989"),
    (1, 1, 0.5, 90, "0.1242689099"), (3, 1, 2, 90, "0.0499067888"), (1, 1, 1, 30, "0.1759230649"),
    (1, 1, 1, 60, "0.1059760167"), (1, 1, 1, 120, "0.0235541231"), (1, 2, 1, 150, "0.0076126802"),
    (2, 1, 0.5, 45, "0.3625923702"),
]


@pytest.mark.parametrize("a,b,c,phi,F", TILTED)
def test_tilted_rectangle_table(a, b, c, phi, F):
    check(cf.element_to_tilted_rectangle(a, b, c, D(phi)), F)
    if phi == 90:
        check(cf.element_to_perpendicular_rectangle(a, b, c), F)
    # the geometry of case_tilted_rectangle realises the same number (exact Lambert, independent)
    case = cf.case_tilted_rectangle(a, b, c, D(phi))
    check(case.mesh_exact, F)
    assert abs(cf.lambert_mesh(case.point, case.normal, case.vertices, case.triangles) - case.exact) < 1e-13


def test_tilted_rectangle_without_sqrt_is_wrong():
    """The public transcription with V = 1/(N^2 + L^2 - 2NL cos phi) (no square root) does not
    reproduce the table; ours does (tested above)."""
    N, L, p = 1.0, 1.0, D(30)
    V = 1 / (N * N + L * L - 2 * N * L * math.cos(p))
    W = math.sqrt(1 + L * L * math.sin(p) ** 2)
    wrong = (math.atan(1 / L) + V * (N * math.cos(p) - L) * math.atan(V)
             + math.cos(p) / W * (math.atan((N - L * math.cos(p)) / W) + math.atan(L * math.cos(p) / W))) / (2 * math.pi)
    assert abs(wrong - 0.1759230649) > 1e-2


PARALLEL = [(1, 1, 0.1, "0.8269945224"), (1, 1, 0.25, "0.6320364"), (1, 1, 0.5, "0.4152532836"),
            (1, 1, 1, "0.1998248957"), (1, 1, 2, "0.0685895888"), (1, 1, 5, "0.0124040"),
            (2, 1, 1, "0.2858753849"), (1, 1.5, 0.5, "0.4755764365")]  # §1.4


@pytest.mark.parametrize("a,b,c,F", PARALLEL)
def test_parallel_rectangles_table(a, b, c, F):
    check(cf.parallel_rectangles(a, b, c), F)


DISKS = [(1, 1, 0.1, "0.9048751"), (1, 1, 0.25, "0.7793044"), (1, 1, 0.5, "0.6096118"),
         (1, 1, 1, "0.3819660113"), (1, 1, 2, "0.1715728753"), (1, 1, 5, "0.0370880"),
         (0.1, 0.2, 0.5, "0.1339312527"), (0.5, 1, 2, "0.1922359360")]  # §1.5


@pytest.mark.parametrize("r1,r2,a,F", DISKS)
def test_coaxial_disks_table(r1, r2, a, F):
    check(cf.coaxial_disks(r1, r2, a), F)


def test_coaxial_disks_equal_at_a_equals_r():
    assert abs(float(cf.coaxial_disks(1.0, 1.0, 1.0)) - (3 - math.sqrt(5)) / 2) < 1e-15


PERP = [(1, 1, 1, "0.2000437761"), (1, 1, 2, "0.1164263014"), (2, 1, 1, "0.2328526028"),
        (0.5, 1, 0.5, "0.2406360062"), (3, 2, 1, "0.3081402930"), (1, 1, 0.5, "0.2923733582"),
        (0.5, 1, 1, "0.1461866791")]  # §1.6: h, l, w


@pytest.mark.parametrize("h,l,w,F", PERP)
def test_perpendicular_rectangles_table(h, l, w, F):
    check(cf.perpendicular_rectangles_common_edge(h, l, w), F)


def test_perpendicular_rectangles_reciprocity():
    f = cf.perpendicular_rectangles_common_edge
    assert abs(2 * float(f(1, 1, 2)) - float(f(2, 1, 1))) < 1e-15
    check(f(2, 1, 1), "0.2328526")


@settings(max_examples=200, deadline=None)
@given(st.floats(0.05, 20), st.floats(0.05, 20), st.floats(0.05, 20))
def test_perpendicular_rectangles_reciprocity_random(h, l, w):
    f = cf.perpendicular_rectangles_common_edge
    assert abs(w * float(f(h, l, w)) - h * float(f(w, l, h))) <= 1e-12 * max(w, h)


SPHERE = [  # §1.7, r = 1: (height, lateral) of the centre, F
    ((2, 0), "0.25"), ((3, 0), "0.1111111"), ((5, 0), "0.04"),
    ((2 * math.cos(D(30)), 2 * math.sin(D(30))), "0.2165063509"),
    ((3 * math.cos(D(60)), 3 * math.sin(D(60))), "0.0555555556"),
    ((0.5, 2), "0.0626439828"), ((0, 2), "0.0288344428"), ((-0.5, 2), "0.0055767769"),
    ((0.5, 1.5), "0.1410435112"), ((-0.9, 1.2), "0.000474075"),
]


@pytest.mark.parametrize("pos,F", SPHERE)
def test_sphere_table(pos, F):
    check(cf.element_to_sphere(pos[0], pos[1], 1.0), F)
    # scale invariance (the Fortran #19 bug would break this for r != 1)
    check(cf.element_to_sphere(2.5 * pos[0], 2.5 * pos[1], 2.5), F)


def test_sphere_named_cases():
    check(cf.element_to_sphere_facing(2, 1), "0.25")
    check(cf.element_to_sphere_tilted(2, 1, D(30)), "0.2165063509")
    check(cf.element_to_sphere_tilted(3, 1, D(60)), "0.0555555556")
    check(cf.element_to_sphere_edge_on(1.5, 1), "0.0741100731")
    check(cf.element_to_sphere_edge_on(4, 1), "0.0033800677")
    with pytest.raises(ValueError):
        cf.element_to_sphere_tilted(2, 1, D(61))  # crosses the horizon: #18 does not apply


def test_sphere_fortran_bug_branch():
    """H >= 1 branch must use H in units of r. With r = 2 at height 4: F = (r/h)^2 = 0.25, while the
    dimensional H/X^1.5 of the public Fortran VIEW #19 would give 4 / 4^3 = 1/16."""
    assert abs(float(cf.element_to_sphere(4.0, 0.0, 2.0)) - 0.25) < 1e-15
    H, X = 4.0, (4.0 / 2.0) ** 2
    assert abs(H / X ** 1.5 - 0.25) > 0.1


def test_sphere_to_element_and_point_source():
    check(cf.sphere_to_coaxial_disk(0.5, 1), "0.2763932")
    check(cf.sphere_to_coaxial_disk(0.5, 1), "0.2764")  # EES F3D_16
    check(cf.point_source_to_rectangle_corner(0.5, 0.5, 0.5), "0.0416667")
    assert abs(float(cf.point_source_to_rectangle_corner(0.5, 0.5, 0.5)) - 1 / 24) < 1e-15
    check(cf.point_source_to_rectangle_corner(0.5, 0.5, 0.5), "0.04167")  # EES f3d_7
    check(cf.point_source_to_rectangle_corner(1, 2, 0.5), "0.0836041")
    check(cf.point_source_to_rectangle_corner(1, 2, 0.5), "0.0836")  # EES FDiff_5
    # a facing element receives 1/(4 pi h^2) per unit area whatever the sphere radius
    for r in (0.1, 0.5, 1.0):
        assert abs(float(cf.sphere_to_element_per_area(2.0, 0.0, r)) - 1 / (4 * math.pi * 4)) < 1e-15


CONC = [  # §1.8: r1, r2, h, F12, F21, F22, (MC F22, sigma)
    (0.5, 1, 2, "0.8252558204", "0.4126279102", "0.3285982512", (0.32863, 0.00033)),
    (1, 2, 1, "0.4645489965", "0.2322744982", "0.1377286140", (0.13768, 0.00024)),
    (1, 2, 2, "0.6742120550", None, "0.2284810190", None),
    (0.25, 1, 1, "0.5735268099", "0.1433817025", "0.3074943487", (0.30772, 0.00033)),
    (1, 1.5, 10, "0.9621989131", "0.6414659420", "0.3008047074", (0.30090, 0.00032)),
]


@pytest.mark.parametrize("r1,r2,h,F12,F21,F22,mc", CONC)
def test_concentric_cylinders_table(r1, r2, h, F12, F21, F22, mc):
    check(cf.concentric_cylinders_inner_to_outer(r1, r2, h), F12)
    if F21:
        check(cf.concentric_cylinders_outer_to_inner(r1, r2, h), F21)
    check(cf.concentric_cylinders_outer_to_itself(r1, r2, h), F22)
    if mc:
        assert abs(float(cf.concentric_cylinders_outer_to_itself(r1, r2, h)) - mc[0]) < 3 * mc[1]


def test_concentric_cylinders_long_limit():
    check(cf.concentric_cylinders_inner_to_outer(1, 2, 1e4), "0.99993")
    assert abs(float(cf.concentric_cylinders_inner_to_outer(1, 2, 1e7)) - 1) < 1e-6
    check(cf.concentric_cylinders_outer_to_inner(0.5, 1, 2), "0.4126")  # EES FDiff_13


CYL = [(2, 1, "0.1946823495"), (2, 2, "0.2361174307"), (2, 4, "0.2477420814"), (1.5, 2, "0.3296819878"),
       (5, 10, "0.0974354508"), (3, 0.5, "0.0477240404"), (10, 100, "0.0499836283")]  # §1.9 (h/r, l/r)
CYL_MID = [(4, 40, "0.24958491"), (20, 40, "0.04154672"), (40, 40, "0.01394903")]
CFL = [(0.05, "1.019e-1"), (0.25, "6.063e-3"), (0.5, "1.532e-3"), (1, "3.831e-4"), (2, "9.568e-5"),
       (3, "4.250e-5")]


@pytest.mark.parametrize("h,l,F", CYL)
def test_cylinder_end_plane_table(h, l, F):
    check(cf.element_to_cylinder_end_plane(h, l, 1.0), F)
    check(cf.element_to_cylinder_end_plane(0.3 * h, 0.3 * l, 0.3), F)


@pytest.mark.parametrize("h,l,F", CYL_MID)
def test_cylinder_middle_table(h, l, F):
    check(cf.element_to_cylinder_middle(h, l, 1.0), F)


@pytest.mark.parametrize("D_m,F", CFL)
def test_cfl_tube_table(D_m, F):
    check(cf.element_to_cylinder_middle(D_m, 0.100, 0.006), F)


INF = [(1, 0.5, "0.1360122922"), (1, 1, "0.1106959696"), (1, 2, "0.0813757897"), (0.5, 0.3, "0.1299655463")]


@pytest.mark.parametrize("r,s,F", INF)
def test_infinite_cylinders_table(r, s, F):
    check(cf.infinite_parallel_cylinders(r, s), F)


def test_ees_examples():
    check(cf.parallel_rectangles(1, 1.5, 0.5), "0.4756")  # f3d_1
    check(cf.coaxial_disks(0.1, 0.2, 0.5), "0.1339")  # f3d_3
    check(cf.coaxial_disks(0.5, 1, 2), "0.1922")  # FDiff_8, f3d_3
    # F3D_19: annulus (0.1, 0.2) on the base of a cylinder (r 0.2, h 0.5) to its inside wall
    f = 1 - (0.04 * float(cf.coaxial_disks(0.2, 0.2, 0.5)) - 0.01 * float(cf.coaxial_disks(0.1, 0.2, 0.5))) / 0.03
    check(f, "0.8806")  # EES prints 0.8806
    # a recomputation to five decimals reads 0.88057; the disk algebra gives 0.8805806, so
    # the printed digit is truncated, not rounded (off by 1.06e-5 = one unit in the 5th decimal)
    assert abs(f - 0.8805806154) < 5e-11 and abs(f - 0.88057) < 1.1e-5


def test_hemicube_and_single_plane_numbers():
    top = float(cf.element_to_parallel_rectangle_centred(2, 2, 1))
    check(top, "0.5541264240")
    check(1 - top, "0.4458735760")  # the four side faces (§4.1)
    # Sillion & Puech single plane: centred square of half-width a at unit height (§4.1)
    for a, s in [(1, "0.5541"), (2, "0.8310"), (3, "0.9169"), (5, "0.9683"), (10, "0.99189"), (20, "0.99796")]:
        check(cf.element_to_parallel_rectangle_centred(2 * a, 2 * a, 1), s)


PROX = [(0.05, "0.907853", "0.991886"), (0.1, "0.826995", "0.968340"), (0.25, "0.632036", "0.831029"),
        (0.5, "0.415253", "0.554126"), (1, "0.199825", "0.239456"), (2, "0.068590", "0.073478"),
        (5, "0.012404", "0.012565")]  # §4.3


@pytest.mark.parametrize("gap,area,point", PROX)
def test_proximity_table(gap, area, point):
    check(cf.parallel_rectangles(1, 1, gap), area)
    check(cf.element_to_parallel_rectangle_centred(1, 1, gap), point)


def test_five_times_rule_for_a_disk():
    """§4.3: point-source approximation of a disk of diameter Dd on axis at distance d."""
    for ratio, pct in [(1, 25), (2, 6.25), (3, 2.8), (5, 1.0), (10, 0.25)]:
        r, d = 0.5, float(ratio)
        exact = float(cf.element_to_coaxial_disk(d, r))
        point = r * r / (d * d)
        assert abs(100 * (point / exact - 1) - pct) <= 0.05 * (1 if pct != 2.8 else 0.6) + 1e-9


# ----------------------------------------------------------------------------------------------------
# Horizon cases C1-C3 (§2), with an independent Lambert implementation
# ----------------------------------------------------------------------------------------------------

def _unclipped_abs(p, n, poly):
    R = poly - p
    R = R / np.linalg.norm(R, axis=1)[:, None]
    Rn = np.roll(R, -1, axis=0)
    cr = np.cross(R, Rn)
    sn = np.linalg.norm(cr, axis=1)
    return abs(float((np.arctan2(sn, (R * Rn).sum(1)) * (cr @ n) / sn).sum()) / (2 * math.pi))


@pytest.mark.parametrize("name", ["C1", "C2", "C3"])
def test_horizon_cases(name):
    d = cf.HORIZON_CASES[name]
    case = cf.case_horizon(name)
    check(case.mesh_exact, f"{d['clipped']:.10f}")
    uncl = _unclipped_abs(d["point"], d["normal"], d["polygon"])
    if name == "C1":
        assert uncl < 1e-15
        check(2 * float(cf.element_to_perpendicular_rectangle(0.5, 0.5, 1.0)), "0.0278553824")
    elif name == "C2":
        check(uncl, "0.2187046814")
    else:
        check(uncl, "0.0280")
        assert case.mesh_exact == 0.0
    q = bf.form_factor_quadrature_mesh(case.point, case.normal, case.vertices, case.triangles)
    assert abs(q.value - d["clipped"]) < 5e-11 + 1e-9 * d["clipped"]


# ----------------------------------------------------------------------------------------------------
# Limits, superposition and consistency between formulas
# ----------------------------------------------------------------------------------------------------

def test_off_axis_disk_tends_to_on_axis():
    for h, r in [(1, 1), (2, 1), (1, 2), (3, 0.5)]:
        on = float(cf.element_to_coaxial_disk(h, r))
        assert float(cf.element_to_parallel_disk_offset(h, r, 0.0)) == pytest.approx(on, rel=1e-15)
        prev = None
        for a in (1e-1, 1e-2, 1e-3, 1e-4, 1e-6):
            dev = abs(float(cf.element_to_parallel_disk_offset(h, r, a)) - on)
            assert prev is None or dev < prev or dev < 1e-12
            prev = dev
        assert prev < 1e-11


def test_tube_tends_to_infinite_limit():
    for h in (1.5, 2.0, 4.0, 10.0, 40.0):
        assert abs(float(cf.element_to_cylinder_middle(h, 1000 * h, 1.0)) * h - 1.0) < 1e-6
        # monotone approach from below
        f = [float(cf.element_to_cylinder_middle(h, l, 1.0)) for l in (10, 100, 1000)]
        assert f[0] < f[1] < f[2] < 1 / h


def test_sphere_continuity_and_branches():
    eps = 1e-8
    for L in (0.3, 1.0, 1.5, 3.0):
        # H = 1: the horizon branch meets the fully-visible branch (|jump| <= slope x 2 eps)
        assert abs(float(cf.element_to_sphere(1 + eps, L)) - float(cf.element_to_sphere(1 - eps, L))) < 1e-7
        # H = -1: the horizon branch vanishes where the sphere disappears
        assert 0.0 <= float(cf.element_to_sphere(-1 + eps, L)) < 1e-7
        assert float(cf.element_to_sphere(-1 - eps, L)) == 0.0
    for h in (1.2, 1.5, 2.0, 4.0, 10.0):
        assert abs(float(cf.element_to_sphere(0.0, h)) - float(cf.element_to_sphere_edge_on(h, 1.0))) < 1e-15
        assert float(cf.element_to_sphere(h, 0.0)) == pytest.approx(float(cf.element_to_sphere_facing(h, 1)), rel=1e-15)
    # #18 = #19 wherever #18 applies
    for h, phi in [(2, 0.1), (2, D(60)), (5, 1.3), (1.5, math.acos(1 / 1.5))]:
        a = float(cf.element_to_sphere_tilted(h, 1.0, phi))
        b = float(cf.element_to_sphere(h * math.cos(phi), h * math.sin(phi)))
        assert abs(a - b) < 1e-14
    # monotone in height through the whole horizon crossing (and beyond, up to the maximum of
    # H / X^1.5 at H = L / sqrt(2))
    H = np.linspace(-1.2, 1.5 / math.sqrt(2), 2001)
    F = cf.element_to_sphere(H, 1.5)
    assert np.all(np.diff(F) >= -1e-15)


def test_sphere_is_point_to_sphere_vector_form():
    v = float(cf.element_to_sphere_at([1, 2, 3], [0, 0, 2], [1 + 2.0, 2, 3 + 0.5], 1.0))
    check(v, "0.0626439828")


@settings(max_examples=150, deadline=None)
@given(st.floats(-3, 3), st.floats(0.01, 3), st.floats(-3, 3), st.floats(0.01, 3), st.floats(0.05, 3))
def test_offset_rectangle_matches_lambert(x0, wx, y0, wy, c):
    """Superposition of signed corner rectangles = exact Lambert on the polygon, for rectangles that do
    and do not contain the foot point."""
    x1, y1 = x0 + wx, y0 + wy
    case = cf.case_rectangle_offset(x0, x1, y0, y1, c)
    assert abs(case.exact - case.mesh_exact) < 1e-13


def test_offset_rectangle_superposition_identities():
    f = cf.element_to_parallel_rectangle_offset
    # additivity, rectangles not containing the foot point, and symmetry
    assert abs(float(f(0.3, 1.2, 0.2, 0.9, 1) + f(1.2, 2.0, 0.2, 0.9, 1) - f(0.3, 2.0, 0.2, 0.9, 1))) < 1e-16
    assert abs(float(f(0.3, 1.2, 0.2, 0.9, 1) - f(-1.2, -0.3, -0.9, -0.2, 1))) < 1e-16
    assert abs(float(f(-0.4, 1.0, -0.2, 0.7, 1) - (f(-0.4, 0, -0.2, 0, 1) + f(0, 1.0, -0.2, 0, 1)
                                                   + f(-0.4, 0, 0, 0.7, 1) + f(0, 1.0, 0, 0.7, 1)))) < 1e-16
    assert float(f(1, 1, 0, 2, 1)) == 0.0
    # a huge plane fills the hemisphere
    assert abs(float(f(-1e7, 1e7, -1e7, 1e7, 1)) - 1) < 1e-6


def _gl(n, a, b):
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (b - a) * x + 0.5 * (b + a), 0.5 * (b - a) * w


def test_parallel_rectangles_is_integral_of_offset_element_factor():
    """#38 = mean over the receiver rectangle of the superposed #10 (independent formulas)."""
    for a, b, c in [(1, 1, 1), (2, 1, 1), (1, 1.5, 0.5), (1, 1, 0.1)]:
        xs, wx = _gl(60, 0, a)
        ys, wy = _gl(60, 0, b)
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        f = cf.element_to_parallel_rectangle_offset(-X, a - X, -Y, b - Y, c)
        val = float((wx[:, None] * wy[None, :] * f).sum()) / (a * b)
        assert abs(val - float(cf.parallel_rectangles(a, b, c))) < 1e-12


def test_coaxial_disks_is_integral_of_off_axis_element_factor():
    for r1, r2, a in [(1, 1, 1), (0.1, 0.2, 0.5), (0.5, 1, 2), (1, 0.5, 0.3)]:
        rho, w = _gl(80, 0, r1)
        val = float((w * cf.element_to_parallel_disk_offset(a, r2, rho) * 2 * rho).sum()) / r1 ** 2
        tol = 1e-12 if r1 <= r2 else 1e-5  # a kink under the rim of the smaller disk (r1 > r2)
        assert abs(val - float(cf.coaxial_disks(r1, r2, a))) < tol


def test_perpendicular_rectangles_is_integral_of_element_factor():
    """#39 = mean over A1 of two #11 corner rectangles; x = w u^2 weakens the edge singularity."""
    for h, l, w in [(1, 1, 1), (2, 1, 1), (3, 2, 1)]:
        u, wu = _gl(64, 0, 1)
        y, wy = _gl(64, 0, l)
        x = w * u * u
        jx = 2 * w * u * wu
        X, Y = np.meshgrid(x, y, indexing="ij")
        f = cf.element_to_perpendicular_rectangle(h, Y, X) + cf.element_to_perpendicular_rectangle(h, l - Y, X)
        val = float((jx[:, None] * wy[None, :] * f).sum()) / (w * l)
        assert abs(val / float(cf.perpendicular_rectangles_common_edge(h, l, w)) - 1) < 1e-6


@pytest.mark.slow
def test_cylinder_formula_against_fine_prism():
    """#15 against exact Lambert over a 2048-sided prism (faceting error ~ 2e-7)."""
    for h, l in [(2, 1), (1.5, 2), (5, 10)]:
        V, T = cf.cylinder_mesh([0, 0, 0], [0, 0, l], 1.0, 2048, 1, False, "perimeter")
        got = cf.lambert_mesh([h, 0, 0], [-1, 0, 0], V, T)
        assert abs(got / float(cf.element_to_cylinder_end_plane(h, l, 1.0)) - 1) < 1e-6


# ----------------------------------------------------------------------------------------------------
# Geometry generators
# ----------------------------------------------------------------------------------------------------

def _normals(V, T):
    c = V[T]
    return np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), c.mean(axis=1)


def test_rectangle_mesh_faces_the_point():
    for f in ([0.3, 0.2, 5.0], [0.3, 0.2, -5.0]):
        V, T = cf.rectangle_mesh([0, 0, 0], [2, 0, 0], [0, 1, 0], f, 3, 2)
        assert V.shape == (12, 3) and T.shape == (12, 3)
        n, c = _normals(V, T)
        assert np.all(((np.asarray(f) - c) * n).sum(1) > 0)
        assert abs(0.5 * np.linalg.norm(n, axis=1).sum() - 2.0) < 1e-14
    with pytest.raises(ValueError):
        cf.rectangle_mesh([0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 0])


def test_disk_polygons():
    nrm = np.array([0.2, -0.3, 0.9])
    poly = cf.disk_polygon_equal_area([1, 2, 3], nrm, 0.7, 64)
    V, T = cf.polygon_mesh(poly)
    n, _ = _normals(V, T)
    assert np.allclose(n / np.linalg.norm(n, axis=1)[:, None], nrm / np.linalg.norm(nrm))
    assert abs(0.5 * np.linalg.norm(n, axis=1).sum() - math.pi * 0.49) < 1e-13
    Vd, Td = cf.disk_mesh([1, 2, 3], nrm, 0.7, 64)
    nd, _ = _normals(Vd, Td)
    assert abs(0.5 * np.linalg.norm(nd, axis=1).sum() - math.pi * 0.49) < 1e-13


@pytest.mark.parametrize("h,r,a", [(1, 1, 0), (1, 1, 0.5), (1, 1, 1.0), (2, 1, 1.5), (1, 1, 2)])
def test_disk_polygon_equal_area_residual(h, r, a):
    """Documented residual: 4th order, <= 2.5e-6 at n = 32, <= 1e-9 at n = 256."""
    ex = float(cf.element_to_parallel_disk_offset(h, r, a))
    for n, tol in [(32, 2.6e-6), (256, 1e-9)]:
        case = cf.case_disk(h, r, a, n)
        assert abs(case.mesh_exact / ex - 1) < tol
        assert case.exact == pytest.approx(ex, rel=1e-15)


def test_sphere_mesh_properties():
    for s in (0, 1, 3):
        V, T = cf.sphere_mesh([1, -2, 0.5], 0.7, s)
        assert len(T) == 20 * 4 ** s and len(V) == 10 * 4 ** s + 2
        assert cf.mesh_is_closed(V, T)
        assert np.allclose(np.linalg.norm(V - [1, -2, 0.5], axis=1), 0.7)
        n, c = _normals(V, T)
        assert np.all(((c - [1, -2, 0.5]) * n).sum(1) > 0)  # outward
        assert cf.signed_volume(V, T) > 0
    V, T = cf.sphere_mesh([0, 0, 0], 1.0, 3, scale="area")
    n, _ = _normals(V, T)
    assert abs(0.5 * np.linalg.norm(n, axis=1).sum() - 4 * math.pi) < 1e-12


def test_cylinder_mesh_properties():
    V, T = cf.cylinder_mesh([0, 0, 0], [1, 1, 1], 0.3, 24, 5, capped=True)
    assert len(V) == 24 * 6 + 2 and len(T) == 2 * 24 * 5 + 2 * 24
    assert cf.mesh_is_closed(V, T)
    vol = cf.signed_volume(V, T)
    poly_area = 0.5 * 24 * 0.09 * math.sin(2 * math.pi / 24)
    assert abs(vol - poly_area * math.sqrt(3)) < 1e-12
    Vo, To = cf.cylinder_mesh([0, 0, 0], [0, 0, 2], 1.0, 16, 2, capped=False)
    assert not cf.mesh_is_closed(Vo, To)
    n, c = _normals(Vo, To)
    radial = c.copy()
    radial[:, 2] = 0
    assert np.all((radial * n).sum(1) > 0)
    Vi, Ti = cf.flip(Vo, To)
    n, _ = _normals(Vi, Ti)
    assert np.all((radial * n).sum(1) < 0)
    for sc, want in [("area", math.pi), ("perimeter", None)]:
        V, T = cf.cylinder_mesh([0, 0, 0], [0, 0, 1], 1.0, 12, 1, True, sc)
        if want:
            assert abs(cf.signed_volume(V, T) - want) < 1e-12
        else:
            ring = V[:12]
            per = np.linalg.norm(ring - np.roll(ring, -1, axis=0), axis=1).sum()
            assert abs(per - 2 * math.pi) < 1e-12


@pytest.mark.slow
def test_curved_cases_within_documented_faceting():
    c = cf.case_sphere(0.5, 2.0, 1.0, 4)
    assert abs(c.mesh_exact / c.exact - 1) < 1.6e-3
    c = cf.case_sphere_edge_on(2.0, 1.0, 4, "area")
    assert abs(c.mesh_exact / c.exact - 1) < 2e-4
    c = cf.case_cylinder_middle(2, 2, 1, 256)
    assert abs(c.mesh_exact / c.exact - 1) < 3e-5
    c = cf.case_cylinder_end_plane(2, 1, 1, 256, capped=True)
    assert abs(c.mesh_exact / c.exact - 1) < 5e-5


def test_pairs_face_each_other():
    for pair in (cf.pair_parallel_rectangles(1, 2, 0.5), cf.pair_coaxial_disks(0.5, 1, 2, 64),
                 cf.pair_perpendicular_rectangles(2, 1, 1)):
        n1, c1 = _normals(pair.vertices1, pair.triangles1)
        n2, c2 = _normals(pair.vertices2, pair.triangles2)
        assert np.all(((c2.mean(0) - c1) * n1).sum(1) > 0)
        assert np.all(((c1.mean(0) - c2) * n2).sum(1) > 0)
        a1 = 0.5 * np.linalg.norm(n1, axis=1).sum()
        a2 = 0.5 * np.linalg.norm(n2, axis=1).sum()
        assert abs(a1 * pair.F12 - a2 * pair.F21) < 1e-12
    p = cf.pair_concentric_cylinders(0.5, 1, 2, 32, 2)
    n1, c1 = _normals(p.vertices1, p.triangles1)
    n2, c2 = _normals(p.vertices2, p.triangles2)
    assert np.all((c1[:, :2] * n1[:, :2]).sum(1) > 0) and np.all((c2[:, :2] * n2[:, :2]).sum(1) < 0)
    check(p.F22, "0.3285982512")


# ----------------------------------------------------------------------------------------------------
# Brute force against closed forms
# ----------------------------------------------------------------------------------------------------

def _both(case, **kw):
    mc = bf.form_factor_mc(case.point, case.normal, case.vertices, case.triangles, case.emit_mask, **kw)
    q = bf.form_factor_quadrature_mesh(case.point, case.normal, case.vertices, case.triangles, case.emit_mask)
    return mc, q


@pytest.mark.parametrize("case", [cf.case_rectangle_corner(1, 1, 1), cf.case_rectangle_centred(1, 1, 1, 4, 4),
                                  cf.case_tilted_rectangle(1, 1, 1, D(30))], ids=["corner", "centred", "tilted30"])
def test_brute_force_rectangles(case):
    mc, q = _both(case)
    assert abs(mc.value - case.exact) < 4 * mc.stderr and mc.stderr < 2e-4
    assert abs(q.value - case.exact) < 1e-10 * case.exact and q.stderr < 1e-8


def test_brute_force_sphere_crossing_horizon():
    case = cf.case_sphere(0.5, 2.0, 1.0, 3)  # 1280 triangles, partly below the horizon
    mc, q = _both(case)
    assert abs(mc.value - case.mesh_exact) < 4 * mc.stderr
    assert abs(q.value - case.mesh_exact) < 1e-9 * case.mesh_exact
    # faceting (documented on sphere_mesh: -5.7e-3 at s = 3)
    assert abs(case.mesh_exact / case.exact - 1) < 7e-3
    assert abs(mc.value - case.exact) < 4 * mc.stderr + 7e-3 * case.exact


@pytest.mark.parametrize("backwards", [False, True], ids=["non-emitting occluder", "back-facing emitter"])
def test_brute_force_occluded_square(backwards):
    case = cf.case_occluded_square(occluder_emits_backwards=backwards)
    mc = bf.form_factor_mc(case.point, case.normal, case.vertices, case.triangles, case.emit_mask)
    assert abs(mc.value - case.exact) < 4 * mc.stderr
    q = bf.form_factor_quadrature_mesh(case.point, case.normal, case.vertices, case.triangles,
                                       case.emit_mask, refine_levels=7)
    assert abs(q.value - case.exact) < q.stderr and abs(q.value - case.exact) < 2e-5
    unocc = float(cf.element_to_parallel_rectangle_centred(1, 1, 1))
    assert case.exact < unocc - 0.03  # the occluder matters


def test_brute_force_occluder_finer_meshes():
    case = cf.case_occluded_square(n=3)
    q = bf.form_factor_quadrature_mesh(case.point, case.normal, case.vertices, case.triangles,
                                       case.emit_mask, refine_levels=7)
    assert abs(q.value - case.exact) < q.stderr and abs(q.value - case.exact) < 2e-5


def test_brute_force_one_sided_and_horizon():
    V, T = cf.rectangle_mesh([-0.5, -0.5, 1], [1, 0, 0], [0, 1, 0], [0, 0, 5])  # front faces away
    for f in (bf.form_factor_mc, bf.form_factor_quadrature_mesh):
        assert f([0, 0, 0], [0, 0, 1], V, T).value == 0.0
    V, T = cf.rectangle_mesh([-0.5, -0.5, -1], [1, 0, 0], [0, 1, 0], [0, 0, 0])  # below the horizon
    for f in (bf.form_factor_mc, bf.form_factor_quadrature_mesh):
        assert f([0, 0, 0], [0, 0, 1], V, T).value == 0.0
    # the whole hemisphere: a closed box around the receiver, inward-facing
    V, T = cf.sphere_mesh([0, 0, 0], 1.0, 2)
    V, T = cf.flip(V, T)
    assert bf.form_factor_mc([0.1, 0.2, 0.0], [0, 0, 1], V, T).value == 1.0
    q = bf.form_factor_quadrature_mesh([0.1, 0.2, 0.0], [0, 0, 1], V, T)
    assert abs(q.value - 1) < 1e-9


@pytest.mark.slow
def test_brute_force_cylinder_and_disk():
    case = cf.case_cylinder_middle(2, 2, 1, 64, 4)
    q = bf.form_factor_quadrature_mesh(case.point, case.normal, case.vertices, case.triangles)
    assert abs(q.value - case.mesh_exact) < 1e-9 * case.mesh_exact
    mc = bf.form_factor_mc(case.point, case.normal, case.vertices, case.triangles)
    assert abs(mc.value - case.mesh_exact) < 4 * mc.stderr
    case = cf.case_disk(1, 1, 0.5, 128)
    V, T = cf.disk_mesh([0.5, 0, 1], [0, 0, -1], 1, 128)
    q = bf.form_factor_quadrature_mesh(case.point, case.normal, V, T)
    assert abs(q.value - case.mesh_exact) < 1e-9 * case.mesh_exact


def test_malley_stderr_is_calibrated():
    """Over 40 jitter seeds the RMS error / stated stderr is ~0.8 (measured 0.77-1.14 over 200 seeds on
    four geometries; the stated value is meant as a 1-sigma estimate)."""
    case = cf.case_rectangle_corner(1, 1, 1)
    errs, ses = [], []
    for s in range(40):
        e = bf.form_factor_mc(case.point, case.normal, case.vertices, case.triangles, None, 32, 200, seed=s)
        errs.append(e.value - case.exact)
        ses.append(e.stderr)
    ratio = math.sqrt(np.mean(np.square(errs))) / np.mean(ses)
    assert 0.4 < ratio < 1.6


@pytest.mark.slow
def test_concentric_cylinder_factors_by_brute_force():
    """#45 and #44 (not OpenViewFactor's F22) by Malley point factors integrated along the axis
    (faceting ~1e-4 at 96 segments; Malley stderr ~1e-4 per point)."""
    r1, r2, h = 0.5, 1.0, 2.0
    seg = 96
    inner = cf.cylinder_mesh([0, 0, 0], [0, 0, h], r1, seg, 1, False, "perimeter")
    outer = cf.flip(*cf.cylinder_mesh([0, 0, 0], [0, 0, h], r2, seg, 1, False, "perimeter"))
    V, T, part = cf.merge_meshes(inner, outer)
    zs, wz = _gl(6, 0, h)
    a = math.pi / seg  # receiver at the middle of a face, on the face
    Ri = r1 * math.pi / (seg * math.sin(math.pi / seg)) * math.cos(a)
    Ro = r2 * math.pi / (seg * math.sin(math.pi / seg)) * math.cos(a)
    d = np.array([math.cos(a), math.sin(a), 0.0])
    f12 = f22 = 0.0
    var12 = var22 = 0.0
    for z, w in zip(zs, wz):
        e = bf.form_factor_mc(Ri * d + [0, 0, z], d, V, T, part == 1, 64, 400)
        f12 += w * e.value / h
        var12 += (w * e.stderr / h) ** 2
        e = bf.form_factor_mc(Ro * d + [0, 0, z], -d, V, T, part == 1, 64, 400)
        f22 += w * e.value / h
        var22 += (w * e.stderr / h) ** 2
    assert abs(f12 - float(cf.concentric_cylinders_inner_to_outer(r1, r2, h))) < 4 * math.sqrt(var12) + 1e-3
    assert abs(f22 - float(cf.concentric_cylinders_outer_to_itself(r1, r2, h))) < 4 * math.sqrt(var22) + 1e-3
    assert abs(f22 - 0.4319) > 0.05  # the wrong OpenViewFactor F22


def test_references_are_independent_of_the_solver():
    """No reference imports the solver (they share no code with what they check), and brute_force
    shares none with closed_forms either."""
    import ast
    for path in Path(bf.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for name in names:
                assert not name.split(".")[0] == "solver", f"{path.name} imports {name}"
    src = Path(bf.__file__).read_text()
    for bad in ("import closed_forms", "from closed_forms", "from .closed_forms", "import closed_forms"):
        assert bad not in src
