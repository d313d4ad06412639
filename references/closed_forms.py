"""Independent closed-form view factors and the test geometries that realise them.

Pure numpy, no code shared with ``solver``. Every closed form cites its source:

* Modest, *Radiative Heat Transfer*, Appendix D / routine ``VIEW`` configuration numbers ("Modest #n");
* Howell, *A Catalog of Radiation Heat Transfer Configuration Factors* (thermalradiation.net);
* Hamilton & Morgan 1952 (NACA TN 2836) for the tilted rectangle;
* Siegel & Howell, *Thermal Radiation Heat Transfer*;

with the printed example values of the EES Heat Transfer Library's shape-factor pages (F-Chart
Software), which name the Howell catalogue entries they implement.

Conventions used throughout
---------------------------
* F_{dA->A} is the dimensionless view (configuration) factor from a differential receiver element
  to a finite emitter: the cosine-weighted fraction of the receiver's hemisphere that the emitter's
  FRONT side fills, F = (1/pi) * integral V(w) cos(theta) dw. Illuminance from a Lambertian emitter of
  luminance L is E = pi * L * F. The receiver normal is a unit vector; parts of the emitter below the
  receiver's horizon contribute nothing (the closed forms below all include that correctly).
* Lengths are in any consistent unit; all functions depend only on ratios except the per-area
  sphere->element factor (unit 1/length^2).
* Functions are vectorised: array arguments broadcast against each other and the result is a float64
  array (0-d for scalar input). Arguments outside a formula's domain raise ValueError.
* Emitter geometry (GEOMETRY section) is ONE-SIDED: only the side of a triangle/polygon given by the
  right-hand rule on its vertex order emits ("front"). Every generator below orients the front toward
  the receiver (or outward for closed solids), i.e. seen from the receiver the vertices run
  counter-clockwise. Note the sign convention of the Lambert edge sum (Baum, Rushmeier & Winget 1989): its signed
  sum is NEGATIVE for such front-facing polygons; ``lambert_polygon`` below returns the positive F.
* Triangle meshes are (vertices (V,3) float64, triangles (T,3) int64).

Measured discretisation residuals of the meshed geometries (ideal closed form vs. the exact factor of
the polygon / faceted mesh, computed with ``lambert_polygon``/``lambert_mesh``) are documented on
``disk_polygon_equal_area``, ``sphere_mesh`` and ``cylinder_mesh``.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

PI = np.pi

__all__ = [
    # element -> area closed forms
    "element_to_coaxial_disk", "element_to_parallel_disk_offset",
    "element_to_parallel_rectangle_corner", "element_to_parallel_rectangle_centred",
    "element_to_parallel_rectangle_offset", "element_to_perpendicular_rectangle",
    "element_to_tilted_rectangle", "element_to_sphere_facing", "element_to_sphere_tilted",
    "element_to_sphere", "element_to_sphere_at", "element_to_sphere_edge_on",
    "sphere_to_element_per_area", "sphere_to_coaxial_disk", "point_source_to_rectangle_corner",
    "element_to_cylinder_end_plane", "element_to_cylinder_middle",
    # area -> area closed forms
    "infinite_parallel_cylinders", "parallel_rectangles", "coaxial_disks",
    "perpendicular_rectangles_common_edge", "concentric_cylinders_inner_to_outer",
    "concentric_cylinders_outer_to_inner", "concentric_cylinders_outer_to_itself",
    # Lambert reference
    "lambert_polygon", "lambert_mesh",
    # geometry
    "rectangle_polygon", "rectangle_mesh", "disk_polygon", "disk_polygon_equal_area", "disk_mesh",
    "polygon_mesh", "sphere_mesh", "cylinder_mesh", "flip", "merge_meshes", "mesh_is_closed",
    "signed_volume",
    # cases
    "Case", "Pair", "HORIZON_CASES", "case_horizon", "case_disk", "case_rectangle_corner",
    "case_rectangle_centred", "case_rectangle_offset", "case_perpendicular_rectangle",
    "case_tilted_rectangle", "case_sphere", "case_sphere_facing", "case_sphere_tilted",
    "case_sphere_edge_on", "case_cylinder_end_plane", "case_cylinder_middle",
    "case_occluded_square", "pair_parallel_rectangles", "pair_coaxial_disks",
    "pair_perpendicular_rectangles", "pair_concentric_cylinders",
]


def _arr(*xs):
    return [np.asarray(x, dtype=np.float64) for x in xs]


def _require(cond, msg):
    if not np.all(cond):
        raise ValueError(msg)


# =====================================================================================================
# Element -> area closed forms
# =====================================================================================================

def element_to_coaxial_disk(h, r):
    """F from an element to a parallel coaxial disk, element on the axis (Modest #12; Howell B-catalog,
    EES FDiff_8 cites B-22): F = r^2 / (r^2 + h^2).

    h: distance from the element to the disk plane (> 0); r: disk radius (>= 0). The element faces the
    disk (its normal is the disk axis, pointing to the disk)."""
    h, r = _arr(h, r)
    _require(h > 0, "h must be > 0")
    _require(r >= 0, "r must be >= 0")
    return r * r / (r * r + h * h)


def element_to_parallel_disk_offset(h, r, a):
    """F from an element parallel to a disk, a distance a from the disk's axis (Modest #13).

    With H = h/a, R = r/a, Z = 1 + H^2 + R^2 Modest writes F = 1/2 [1 - (Z - 2R^2)/sqrt(Z^2 - 4R^2)];
    here it is evaluated in the algebraically identical dimensional form
    F = 1/2 [1 - (h^2 + a^2 - r^2) / sqrt((h^2 + a^2 + r^2)^2 - 4 r^2 a^2)], which is regular at a = 0
    (where it equals Modest #12). h: distance to the disk plane (> 0), r: disk radius, a >= 0 offset.
    The element's normal is parallel to the disk axis and points to the disk."""
    h, r, a = _arr(h, r, a)
    _require(h > 0, "h must be > 0")
    _require((r >= 0) & (a >= 0), "r and a must be >= 0")
    s = h * h + a * a + r * r
    return 0.5 * (1.0 - (h * h + a * a - r * r) / np.sqrt(s * s - 4.0 * r * r * a * a))


def element_to_parallel_rectangle_corner(a, b, c):
    """F from an element to a parallel a x b rectangle whose corner lies on the element's normal, at
    distance c (Modest #10; Howell B-catalog; Siegel & Howell). With A = a/c, B = b/c:
    F = 1/(2 pi) [A/sqrt(1+A^2) atan(B/sqrt(1+A^2)) + B/sqrt(1+B^2) atan(A/sqrt(1+B^2))].
    a, b >= 0 (0 gives 0), c > 0."""
    a, b, c = _arr(a, b, c)
    _require(c > 0, "c must be > 0")
    _require((a >= 0) & (b >= 0), "a and b must be >= 0")
    A = a / c
    B = b / c
    sa = np.sqrt(1.0 + A * A)
    sb = np.sqrt(1.0 + B * B)
    return (A / sa * np.arctan(B / sa) + B / sb * np.arctan(A / sb)) / (2.0 * PI)


def element_to_parallel_rectangle_centred(a, b, c):
    """F from an element to a parallel a x b rectangle centred on its normal at distance c:
    4 * Modest #10 (a/2, b/2, c)."""
    a, b, c = _arr(a, b, c)
    return 4.0 * element_to_parallel_rectangle_corner(0.5 * a, 0.5 * b, c)


def _signed_corner(x, y, c):
    """Signed integral of cos^2/(pi r^2)-kernel over [0, x] x [0, y] (orientation-signed Modest #10)."""
    return np.sign(x) * np.sign(y) * element_to_parallel_rectangle_corner(np.abs(x), np.abs(y), c)


def element_to_parallel_rectangle_offset(x0, x1, y0, y1, c):
    """F from an element at the origin, normal +z, to the rectangle [x0, x1] x [y0, y1] in the plane
    z = c > 0 (any position: it may or may not contain the foot point (0, 0)). Superposition of corner
    rectangles (Modest #10) with signs: with G(x, y) = sign(x) sign(y) F_corner(|x|, |y|, c), which
    is the signed integral of the kernel over [0, x] x [0, y],
    F = G(x1, y1) - G(x0, y1) - G(x1, y0) + G(x0, y0). Requires x0 <= x1, y0 <= y1."""
    x0, x1, y0, y1, c = _arr(x0, x1, y0, y1, c)
    _require((x1 >= x0) & (y1 >= y0), "need x0 <= x1 and y0 <= y1")
    return (_signed_corner(x1, y1, c) - _signed_corner(x0, y1, c) - _signed_corner(x1, y0, c)
            + _signed_corner(x0, y0, c))


def element_to_perpendicular_rectangle(a, b, c):
    """F from an element to a rectangle in a plane perpendicular to the element's plane (Modest #11; the
    90-degree case of Hamilton & Morgan 1952 / Howell). The rectangle has an edge of length b on the
    line where the planes meet and extends a away from it; the element is a distance c from that line,
    opposite one corner of the rectangle. With X = a/b, Y = c/b:
    F = 1/(2 pi) [atan(1/Y) - Y/sqrt(X^2+Y^2) atan(1/sqrt(X^2+Y^2))].
    Layout of ``case_perpendicular_rectangle``: element (0,0,c) normal +x, rectangle [0,a] x [0,b] x {0}."""
    a, b, c = _arr(a, b, c)
    _require((a > 0) & (b > 0) & (c > 0), "a, b, c must be > 0")
    X = a / b
    Y = c / b
    s = np.sqrt(X * X + Y * Y)
    return (np.arctan(1.0 / Y) - Y / s * np.arctan(1.0 / s)) / (2.0 * PI)


def element_to_tilted_rectangle(a, b, c, phi):
    """F from an element to a rectangle whose plane meets the element's plane at the dihedral angle phi
    (radians, 0 < phi < pi) between the half-plane containing the element and the half-plane
    containing the rectangle (Hamilton & Morgan 1952; Howell; SFPE handbook). Same layout as Modest
    #11: edge b on the meeting line, extent a from it, element a distance c from the line opposite a
    corner. With N = a/b, L = c/b, V = 1/sqrt(N^2 + L^2 - 2 N L cos(phi)) (WITH the square root: a
    public transcription omits it and is wrong) and W = sqrt(1 + L^2 sin^2(phi)):
    F = 1/(2 pi) {atan(1/L) + V (N cos(phi) - L) atan(V)
                  + cos(phi)/W [atan((N - L cos(phi))/W) + atan(L cos(phi)/W)]}.
    At phi = pi/2 this is Modest #11. Layout of ``case_tilted_rectangle``: element (0,0,c) normal +x,
    rectangle spanned by a*(sin phi, 0, cos phi) and b*(0,1,0) from the origin."""
    a, b, c, phi = _arr(a, b, c, phi)
    _require((a > 0) & (b > 0) & (c > 0), "a, b, c must be > 0")
    _require((phi > 0) & (phi < PI), "phi must be in (0, pi)")
    N = a / b
    L = c / b
    cp = np.cos(phi)
    sp = np.sin(phi)
    V = 1.0 / np.sqrt(N * N + L * L - 2.0 * N * L * cp)
    W = np.sqrt(1.0 + L * L * sp * sp)
    return (np.arctan(1.0 / L) + V * (N * cp - L) * np.arctan(V)
            + cp / W * (np.arctan((N - L * cp) / W) + np.arctan(L * cp / W))) / (2.0 * PI)


def element_to_sphere_facing(h, r):
    """F from an element whose normal passes through the centre of a sphere of radius r at distance h
    (Modest #16): F = (r/h)^2, h >= r."""
    h, r = _arr(h, r)
    _require((r > 0) & (h >= r), "need r > 0 and h >= r")
    return (r / h) ** 2


def element_to_sphere_tilted(h, r, phi):
    """F from an element to a sphere (radius r, centre at distance h) whose centre is at angle phi from
    the element's normal, sphere wholly above the horizon, phi <= acos(r/h) (Modest #18):
    F = (r/h)^2 cos(phi). Use ``element_to_sphere`` when the sphere may cross the horizon."""
    h, r, phi = _arr(h, r, phi)
    _require((r > 0) & (h >= r), "need r > 0 and h >= r")
    _require((phi >= 0) & (phi <= np.arccos(r / h) + 1e-15),
             "phi > acos(r/h): the sphere crosses the horizon, use element_to_sphere")
    return (r / h) ** 2 * np.cos(phi)


def element_to_sphere(height, lateral, r=1.0):
    """F from an element to a sphere, general position including a sphere crossing the element's plane
    (Modest #19, with the H >= 1 branch in units of r: the public Fortran VIEW #19 returns H/X**1.5
    with the DIMENSIONAL H there, which is only right for r = 1).

    height: signed distance of the sphere centre along the element normal (negative = behind);
    lateral: distance of the centre from the normal line (>= 0); r: sphere radius. The element must be
    outside the sphere (height^2 + lateral^2 >= r^2). With H = height/r, L = lateral/r, X = L^2 + H^2:
      H >= 1: F = H / X^(3/2);  H <= -1: F = 0;
      |H| < 1, Y = sqrt(X - 1): F = 1/pi [H/X^(3/2) acos(-(H/L) Y) - Y sqrt(1-H^2)/X - asin(Y/L) + pi/2].
    """
    height, lateral, r = _arr(height, lateral, r)
    _require(r > 0, "r must be > 0")
    _require(lateral >= 0, "lateral must be >= 0")
    H = height / r
    L = lateral / r
    X = L * L + H * H
    _require(X >= 1.0 - 1e-12, "the element is inside the sphere")
    X = np.maximum(X, 1.0)
    above = H / X ** 1.5
    with np.errstate(divide="ignore", invalid="ignore"):
        Y = np.sqrt(X - 1.0)
        Ls = np.where(L > 0, L, 1.0)
        mid = (H / X ** 1.5 * np.arccos(np.clip(-(H / Ls) * Y, -1.0, 1.0))
               - Y * np.sqrt(np.clip(1.0 - H * H, 0.0, None)) / X
               - np.arcsin(np.clip(Y / Ls, -1.0, 1.0)) + 0.5 * PI) / PI
    return np.where(H >= 1.0, above, np.where(H <= -1.0, 0.0, np.maximum(mid, 0.0)))


def element_to_sphere_at(point, normal, centre, r):
    """Modest #19 for vectors: receiver point (3,), normal (3,) (normalised here), sphere centre (3,)."""
    p, n, c = _arr(point, normal, centre)
    n = n / np.linalg.norm(n)
    d = c - p
    height = float(d @ n)
    lateral = float(np.linalg.norm(d - height * n))
    return element_to_sphere(height, lateral, r)


def element_to_sphere_edge_on(h, r):
    """F from an element to a sphere whose centre lies in the element's plane at distance h (Modest #17).
    With H = h/r: F = 1/pi [atan(1/sqrt(H^2-1)) - sqrt(H^2-1)/H^2]; equals Modest #19 at height 0."""
    h, r = _arr(h, r)
    _require((r > 0) & (h > r), "need h > r > 0")
    H = h / r
    s = np.sqrt(H * H - 1.0)
    return (np.arctan(1.0 / s) - s / (H * H)) / PI


def sphere_to_element_per_area(height, lateral, r=1.0):
    """Sphere -> element factor per unit receiver area, by reciprocity (Modest, Radiative Heat Transfer, App. D, #16-#19):
    dF_{sphere->dA}/dA = F_{dA->sphere} / (4 pi r^2), unit 1/length^2. For a facing element it is
    1/(4 pi h^2) whatever r: a uniformly emitting sphere acts like an isotropic point source."""
    r = np.asarray(r, dtype=np.float64)
    return element_to_sphere(height, lateral, r) / (4.0 * PI * r * r)


def sphere_to_coaxial_disk(a, rd):
    """F from a sphere to a disk of radius rd whose axis passes through the sphere's centre, the disk
    plane a distance a from the centre (Modest #48; EES F3D_16): F = 1/2 [1 - 1/sqrt(1 + (rd/a)^2)].
    Independent of the sphere's radius (for a sphere that does not cut the disk plane)."""
    a, rd = _arr(a, rd)
    _require((a > 0) & (rd >= 0), "need a > 0, rd >= 0")
    return 0.5 * (1.0 - 1.0 / np.sqrt(1.0 + (rd / a) ** 2))


def point_source_to_rectangle_corner(a, b, d):
    """F from a sphere / isotropic point to an a x b rectangle whose corner is the foot of the
    perpendicular from the point, at distance d: F = Omega / (4 pi), Omega = atan(ab/(d sqrt(a^2+b^2+d^2)))
    (Modest App. D #16-#19; EES f3d_7, FDiff_5)."""
    a, b, d = _arr(a, b, d)
    _require((a >= 0) & (b >= 0) & (d > 0), "need a, b >= 0, d > 0")
    return np.arctan(a * b / (d * np.sqrt(a * a + b * b + d * d))) / (4.0 * PI)


def element_to_cylinder_end_plane(h, l, r):
    """F from an element to the lateral surface of a finite cylinder (radius r, length l); the element
    lies in the plane of one END of the cylinder a distance h > r from the axis, its normal
    perpendicular to the axis and pointing at it (Modest #15, "the fluorescent-tube factor"; Modest
    names it cylinder -> element, the value is F_{dA->cylinder}). With H = h/r, L = l/r,
    X = (1+H)^2 + L^2, Y = (1-H)^2 + L^2:
    F = L/(pi H) {(1/L) atan(L/sqrt(H^2-1)) + (X-2H)/sqrt(XY) atan(sqrt(X(H-1)/(Y(H+1))))
                  - atan(sqrt((H-1)/(H+1)))}.
    Layout of ``case_cylinder_end_plane``: axis from (0,0,0) to (0,0,l), element (h,0,0) normal -x."""
    h, l, r = _arr(h, l, r)
    _require((r > 0) & (h > r) & (l > 0), "need h > r > 0 and l > 0")
    H = h / r
    L = l / r
    X = (1.0 + H) ** 2 + L * L
    Y = (1.0 - H) ** 2 + L * L
    return L / (PI * H) * (np.arctan(L / np.sqrt(H * H - 1.0)) / L
                           + (X - 2.0 * H) / np.sqrt(X * Y) * np.arctan(np.sqrt(X * (H - 1.0) / (Y * (H + 1.0))))
                           - np.arctan(np.sqrt((H - 1.0) / (H + 1.0))))


def element_to_cylinder_middle(h, l, r):
    """F from an element facing the middle of a finite cylinder (radius r, length l), a distance h from
    its axis: 2 * Modest #15 (h, l/2, r). Tends to r/h for l -> infinity.
    Layout of ``case_cylinder_middle``: axis from (0,0,-l/2) to (0,0,l/2), element (h,0,0) normal -x."""
    h, l, r = _arr(h, l, r)
    return 2.0 * element_to_cylinder_end_plane(h, 0.5 * l, r)


# =====================================================================================================
# Area -> area closed forms (escape / reciprocity tests)
# =====================================================================================================

def infinite_parallel_cylinders(r, s):
    """F between two infinitely long parallel cylinders of equal radius r with gap s between their
    surfaces (Modest #35; 2-D): X = 1 + s/(2r), F = 1/pi [asin(1/X) + sqrt(X^2-1) - X]."""
    r, s = _arr(r, s)
    _require((r > 0) & (s >= 0), "need r > 0, s >= 0")
    X = 1.0 + s / (2.0 * r)
    return (np.arcsin(1.0 / X) + np.sqrt(X * X - 1.0) - X) / PI


def parallel_rectangles(a, b, c):
    """F_{1->2} between identical, parallel, directly opposed a x b rectangles a distance c apart
    (Modest #38; Howell C-11 (catalog number unverified); Siegel & Howell). X = a/c, Y = b/c:
    F = 2/(pi X Y) {ln sqrt[(1+X^2)(1+Y^2)/(1+X^2+Y^2)] + X sqrt(1+Y^2) atan(X/sqrt(1+Y^2))
                    + Y sqrt(1+X^2) atan(Y/sqrt(1+X^2)) - X atan X - Y atan Y}."""
    a, b, c = _arr(a, b, c)
    _require((a > 0) & (b > 0) & (c > 0), "a, b, c must be > 0")
    X = a / c
    Y = b / c
    x1 = 1.0 + X * X
    y1 = 1.0 + Y * Y
    return 2.0 / (PI * X * Y) * (0.5 * np.log(x1 * y1 / (x1 + Y * Y))
                                 + X * np.sqrt(y1) * np.arctan(X / np.sqrt(y1))
                                 + Y * np.sqrt(x1) * np.arctan(Y / np.sqrt(x1))
                                 - X * np.arctan(X) - Y * np.arctan(Y))


def coaxial_disks(r1, r2, a):
    """F_{1->2} from a disk of radius r1 to a parallel coaxial disk of radius r2 a distance a away
    (Modest #40; Howell C-41 (catalog number unverified); OpenViewFactor analyticParallelDiscs.m).
    R1 = r1/a, R2 = r2/a, S = 1 + (1 + R2^2)/R1^2: F = 1/2 [S - sqrt(S^2 - 4 (r2/r1)^2)]."""
    r1, r2, a = _arr(r1, r2, a)
    _require((r1 > 0) & (r2 > 0) & (a > 0), "r1, r2, a must be > 0")
    R1 = r1 / a
    R2 = r2 / a
    S = 1.0 + (1.0 + R2 * R2) / (R1 * R1)
    return 0.5 * (S - np.sqrt(S * S - 4.0 * (r2 / r1) ** 2))


def perpendicular_rectangles_common_edge(h, l, w):
    """F_{1->2} from rectangle A1 (w x l) to rectangle A2 (h x l), perpendicular, sharing the edge of
    length l (Modest #39; Howell C-14 (catalog number unverified); OpenViewFactor
    analyticPerpendicularPlates.m). H = h/l, W = w/l:
    F = 1/(pi W) {W atan(1/W) + H atan(1/H) - sqrt(H^2+W^2) atan(1/sqrt(H^2+W^2))
       + 1/4 ln[(1+W^2)(1+H^2)/(1+W^2+H^2) * (W^2(1+W^2+H^2)/((1+W^2)(W^2+H^2)))^(W^2)
                * (H^2(1+H^2+W^2)/((1+H^2)(H^2+W^2)))^(H^2)]}.
    Reciprocity: w F(h, l, w) = h F(w, l, h). The log is evaluated as a sum of logs."""
    h, l, w = _arr(h, l, w)
    _require((h > 0) & (l > 0) & (w > 0), "h, l, w must be > 0")
    H = h / l
    W = w / l
    H2, W2 = H * H, W * W
    s = np.sqrt(H2 + W2)
    lg = (np.log((1 + W2) * (1 + H2) / (1 + W2 + H2))
          + W2 * np.log(W2 * (1 + W2 + H2) / ((1 + W2) * (W2 + H2)))
          + H2 * np.log(H2 * (1 + H2 + W2) / ((1 + H2) * (H2 + W2))))
    return (W * np.arctan(1 / W) + H * np.arctan(1 / H) - s * np.arctan(1 / s) + 0.25 * lg) / (PI * W)


def concentric_cylinders_inner_to_outer(r1, r2, h):
    """F_{1->2} from the outer surface of the inner cylinder (radius r1) to the inner surface of the
    outer cylinder (radius r2), both of length h, ends aligned, open ends (Modest #45; OpenViewFactor
    analyticConcentricCylinders.m F12, term-by-term identical). R = r2/r1, H = h/r1,
    A = H^2+R^2-1, B = H^2-R^2+1, C = H^2+R^2+1:
    F = 1 - A/(4H) - 1/pi [acos(B/A) - sqrt(C^2-4R^2)/(2H) acos(B/(R A)) - B/(2H) asin(1/R)]."""
    r1, r2, h = _arr(r1, r2, h)
    _require((r1 > 0) & (r2 > r1) & (h > 0), "need r2 > r1 > 0 and h > 0")
    R = r2 / r1
    H = h / r1
    A = H * H + R * R - 1.0
    B = H * H - R * R + 1.0
    C = H * H + R * R + 1.0
    return 1.0 - A / (4.0 * H) - (np.arccos(B / A) - np.sqrt(C * C - 4.0 * R * R) / (2.0 * H)
                                   * np.arccos(B / (R * A)) - B / (2.0 * H) * np.arcsin(1.0 / R)) / PI


def concentric_cylinders_outer_to_inner(r1, r2, h):
    """F_{2->1} = F_{1->2} r1/r2 (reciprocity on Modest #45)."""
    r1, r2, h = _arr(r1, r2, h)
    return concentric_cylinders_inner_to_outer(r1, r2, h) * r1 / r2


def concentric_cylinders_outer_to_itself(r1, r2, h):
    """F_{2->2} from the inner surface of the outer cylinder to itself, inner cylinder present (Modest
    #44). R = r2/r1, H = h/r1, AA = H^2 + 4R^2, BB = 4(R^2-1):
    F = 1 - 1/R - (sqrt(AA) - H)/(4R) + 1/pi [(2/R) atan(sqrt(BB)/H)
        - H/(2R) ((sqrt(AA)/H) asin((H^2 (1-2/R^2) + BB)/(AA-4)) - asin((R^2-2)/R^2))].
    NOT the F22 of OpenViewFactor's analyticConcentricCylinders.m, which is wrong (0.4319 instead of
    0.3286 for (0.5, 1, 2))."""
    r1, r2, h = _arr(r1, r2, h)
    _require((r1 > 0) & (r2 > r1) & (h > 0), "need r2 > r1 > 0 and h > 0")
    R = r2 / r1
    H = h / r1
    AA = H * H + 4.0 * R * R
    BB = 4.0 * (R * R - 1.0)
    sA = np.sqrt(AA)
    return (1.0 - 1.0 / R - (sA - H) / (4.0 * R)
            + ((2.0 / R) * np.arctan(np.sqrt(BB) / H)
               - H / (2.0 * R) * ((sA / H) * np.arcsin((H * H * (1.0 - 2.0 / (R * R)) + BB) / (AA - 4.0))
                                  - np.arcsin((R * R - 2.0) / (R * R)))) / PI)


# =====================================================================================================
# Exact point -> polygon factor (Lambert), independent implementation used to measure meshes
# =====================================================================================================

def _clip_halfspace(poly, n, eps=0.0):
    """Sutherland-Hodgman: keep the part of the (k,3) polygon (coordinates relative to the receiver)
    with n.x >= 0."""
    s = poly @ n
    out = []
    k = len(poly)
    for i in range(k):
        a, b = poly[i], poly[(i + 1) % k]
        sa, sb = s[i], s[(i + 1) % k]
        if sa >= eps:
            out.append(a)
        if (sa >= eps) != (sb >= eps):
            out.append(a + (b - a) * (sa / (sa - sb)))
    return np.array(out).reshape(-1, 3)


def lambert_polygon(point, normal, polygon, one_sided=True):
    """Exact F from the element (point, unit normal) to a planar polygon (k,3), clipped at the
    receiver's horizon (Lambert / Hottel / Baum et al. 1989 edge sum).

    one_sided=True: only the polygon's front (right-hand normal of the vertex order) emits; a receiver
    behind the polygon's plane gets 0. one_sided=False: both sides emit (abs of the clipped sum).
    Occlusion is NOT considered."""
    p, n, poly = _arr(point, normal, polygon)
    n = n / np.linalg.norm(n)
    rel = poly - p
    # polygon normal by Newell's method (right-hand rule)
    pn = np.cross(rel, np.roll(rel, -1, axis=0)).sum(axis=0)
    side = float(pn @ rel.mean(axis=0))  # < 0: the receiver is on the front side
    if one_sided and side >= 0.0:
        return 0.0
    clipped = _clip_halfspace(rel, n)
    if len(clipped) < 3:
        return 0.0
    R = clipped / np.linalg.norm(clipped, axis=1)[:, None]
    Rn = np.roll(R, -1, axis=0)
    cr = np.cross(R, Rn)
    sn = np.linalg.norm(cr, axis=1)
    gamma = np.arctan2(sn, (R * Rn).sum(axis=1))
    ok = sn > 0
    S = float((gamma[ok] * (cr[ok] @ n) / sn[ok]).sum()) / (2.0 * PI)
    if one_sided:
        return max(0.0, -S)
    return abs(S)


def lambert_mesh(point, normal, vertices, triangles, emit_mask=None):
    """Sum of one-sided ``lambert_polygon`` over the (emitting) triangles of a mesh, NO occlusion.
    Exact for a convex closed emitter seen from outside (its front-facing triangles are unoccluded)
    and for any unoccluded open emitter."""
    V = np.asarray(vertices, dtype=np.float64)
    T = np.asarray(triangles)
    if emit_mask is not None:
        T = T[np.asarray(emit_mask, dtype=bool)]
    p = np.asarray(point, dtype=np.float64)
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    c = V[T]
    tn = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    front = ((p - c[:, 0]) * tn).sum(axis=1) > 0
    above = ((c - p) @ n > 0).any(axis=1)
    return float(sum(lambert_polygon(p, n, tri) for tri in c[front & above]))


# =====================================================================================================
# Geometry generators (one-sided emitters, front = right-hand normal)
# =====================================================================================================

def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _basis(n):
    """Unit vectors u, w with u x w = n (n unit)."""
    n = _unit(n)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = _unit(np.cross(helper, n))
    w = np.cross(n, u)
    return u, w


def flip(vertices, triangles):
    """The same mesh with every triangle's winding reversed (front and back swapped)."""
    return np.asarray(vertices, dtype=np.float64), np.asarray(triangles)[:, ::-1].copy()


def merge_meshes(*meshes):
    """Concatenate (V, T) meshes; returns (V, T, part) with part (T,) the index of the source mesh."""
    vs, ts, parts = [], [], []
    off = 0
    for i, (v, t) in enumerate(meshes):
        v = np.asarray(v, dtype=np.float64)
        t = np.asarray(t, dtype=np.int64)
        vs.append(v)
        ts.append(t + off)
        parts.append(np.full(len(t), i))
        off += len(v)
    return np.concatenate(vs), np.concatenate(ts), np.concatenate(parts)


def polygon_mesh(polygon):
    """Fan triangulation (V=k, T=k-2) of a convex planar polygon, keeping its orientation."""
    poly = np.asarray(polygon, dtype=np.float64)
    k = len(poly)
    tri = np.stack([np.zeros(k - 2, dtype=np.int64), np.arange(1, k - 1), np.arange(2, k)], axis=1)
    return poly.copy(), tri


def rectangle_polygon(corner, edge_a, edge_b, facing_point):
    """(4,3) rectangle corner, corner+a, corner+a+b, corner+b, ordered so that the right-hand normal
    (front, emitting side) points toward the side of the plane containing facing_point."""
    c, ea, eb, f = _arr(corner, edge_a, edge_b, facing_point)
    poly = np.array([c, c + ea, c + ea + eb, c + eb])
    s = float(np.cross(ea, eb) @ (f - c))
    if s == 0.0:
        raise ValueError("facing_point lies in the rectangle's plane")
    return poly if s > 0 else poly[::-1].copy()


def rectangle_mesh(corner, edge_a, edge_b, facing_point, nx=1, ny=1):
    """Rectangle corner + s edge_a + t edge_b (s, t in [0,1]) as an nx x ny grid of quads, 2 triangles
    each: V = (nx+1)(ny+1) vertices, T = 2 nx ny triangles, right-hand normals all pointing toward
    the side of facing_point (the emitting front faces it)."""
    c, ea, eb, f = _arr(corner, edge_a, edge_b, facing_point)
    s = np.linspace(0.0, 1.0, nx + 1)
    t = np.linspace(0.0, 1.0, ny + 1)
    S, Tt = np.meshgrid(s, t, indexing="ij")
    V = c + S.reshape(-1, 1) * ea + Tt.reshape(-1, 1) * eb
    idx = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
    a0 = idx[:-1, :-1].ravel()
    a1 = idx[1:, :-1].ravel()
    a2 = idx[1:, 1:].ravel()
    a3 = idx[:-1, 1:].ravel()
    tri = np.concatenate([np.stack([a0, a1, a2], 1), np.stack([a0, a2, a3], 1)])
    side = float(np.cross(ea, eb) @ (f - c))
    if side == 0.0:
        raise ValueError("facing_point lies in the rectangle's plane")
    if side < 0:
        tri = tri[:, ::-1]
    return V, np.ascontiguousarray(tri, dtype=np.int64)


def disk_polygon(centre, normal, radius, n_sides, phase=0.0):
    """Regular n_sides-gon INSCRIBED in the disk (circumradius = radius), vertices counter-clockwise
    about ``normal`` so that the right-hand (front, emitting) normal is ``normal`` (point it toward the
    receiver). Its area is smaller than the disk's; see ``disk_polygon_equal_area``."""
    c = np.asarray(centre, dtype=np.float64)
    n = _unit(normal)
    u, w = _basis(n)
    ang = phase + 2.0 * PI * np.arange(n_sides) / n_sides
    return c + radius * (np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * w)


def equal_area_circumradius(radius, n_sides):
    """Circumradius of the regular n-gon whose area equals pi radius^2: r sqrt(2 pi/(n sin(2 pi/n)))."""
    return radius * np.sqrt(2.0 * PI / (n_sides * np.sin(2.0 * PI / n_sides)))


def disk_polygon_equal_area(centre, normal, radius, n_sides, phase=0.0):
    """Like ``disk_polygon`` but with the circumradius scaled so that the n-gon has the disk's area.

    Measured residual (F(n-gon) - F(disk)) / F(disk), exact Lambert on the polygon vs Modest #12/#13,
    phase 0: fourth order in 1/n and nearly the same on and off axis, for (h, r, a) = (1, 1, 0),
    (1, 1, 0.5), (1, 1, 1) (under the rim), (2, 1, 1.5), (1, 1, 2):
    n = 32: -2.2e-6 .. +2.5e-6;  64: 1.5e-7;  128: 9.6e-9;  256: 6.0e-10;  512: 3.7e-11;  1024: 2.3e-12
    (magnitudes; negative except for a > r). The inscribed n-gon (``disk_polygon``) is only second
    order: -3.2e-3 at n = 32, -2.0e-4 at 128, -1.3e-5 at 512 (on axis). So n = 256 equal-area is good to
    1e-9 relative and n = 1024 to 3e-12."""
    return disk_polygon(centre, normal, equal_area_circumradius(radius, n_sides), n_sides, phase)


def disk_mesh(centre, normal, radius, n_sides, equal_area=True, phase=0.0):
    """Triangle-fan mesh of the disk polygon around an added centre vertex: V = n_sides + 1, T = n_sides,
    front (right-hand normal) = ``normal``."""
    poly = (disk_polygon_equal_area if equal_area else disk_polygon)(centre, normal, radius, n_sides, phase)
    V = np.vstack([np.asarray(centre, dtype=np.float64)[None], poly])
    j = np.arange(n_sides)
    tri = np.stack([np.zeros(n_sides, dtype=np.int64), 1 + j, 1 + (j + 1) % n_sides], axis=1)
    return V, tri


def _icosahedron():
    t = (1.0 + 5.0 ** 0.5) / 2.0
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], dtype=float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
                  [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
                  [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], dtype=np.int64)
    return v / np.linalg.norm(v, axis=1)[:, None], f


def _orient_outward(V, T, centre):
    c = V[T]
    nrm = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    inward = (nrm * (c.mean(axis=1) - centre)).sum(axis=1) < 0
    T = T.copy()
    T[inward] = T[inward][:, ::-1]
    return T


def sphere_mesh(centre, r, subdivisions=3, scale="vertex"):
    """Icosphere: icosahedron subdivided ``subdivisions`` times (20 * 4^s triangles, 10 * 4^s + 2
    vertices), outward right-hand normals, watertight (shared vertices).

    scale="vertex": vertices on the sphere (inscribed polyhedron, smaller than the sphere).
    scale="area": vertices scaled so the mesh's surface area is 4 pi r^2 (by Cauchy's formula this makes
    the orientation-averaged projected area, hence the far-field F, right).
    Measured (F(mesh) - F(sphere)) / F(sphere) (exact Lambert over the faceted convex mesh vs Modest
    #19), r = 1, for s = 2 (320 triangles) / 3 (1280) / 4 (5120) / 5 (20480):
      facing h = 2,               vertex: -1.7e-2 / -4.8e-3 / -1.2e-3 / -3.2e-4
                                  area:   +1.4e-3 / -6.6e-5 / -4.9e-5 / -2.0e-5
      height 0.5, lateral 2:      vertex: -2.0e-2 / -5.7e-3 / -1.4e-3 / -3.6e-4
        (crosses the horizon)     area:   +1.7e-3 / -1.5e-4 / -5.8e-5 / -8.6e-6
      height 0 (#17), lateral 2:  vertex: -2.9e-2 / -7.9e-3 / -2.1e-3 / -5.2e-4
                                  area:   +1.4e-3 / -2.8e-4 / -1.7e-4 / -4.9e-5
      height -0.5, lateral 2:     vertex: -4.6e-2 / -1.2e-2 / -3.1e-3 / -8.1e-4
                                  area:   +7.4e-3 / +2.0e-3 / +3.1e-4 / +4.0e-5
    i.e. "vertex" is second order (~ -1.3e-3 x 4^(4-s)); "area" is 5-20x better but not monotone."""
    v, f = _icosahedron()
    for _ in range(subdivisions):
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        e = np.sort(e, axis=1)
        uniq, inv = np.unique(e, axis=0, return_inverse=True)
        inv = inv.reshape(3, -1)
        mid = v[uniq[:, 0]] + v[uniq[:, 1]]
        mid /= np.linalg.norm(mid, axis=1)[:, None]
        m01, m12, m20 = (len(v) + inv[0], len(v) + inv[1], len(v) + inv[2])
        v = np.vstack([v, mid])
        f = np.concatenate([np.stack([f[:, 0], m01, m20], 1), np.stack([f[:, 1], m12, m01], 1),
                            np.stack([f[:, 2], m20, m12], 1), np.stack([m01, m12, m20], 1)])
    c = np.asarray(centre, dtype=np.float64)
    rr = float(r)
    if scale == "area":
        cc = v[f]
        area = 0.5 * np.linalg.norm(np.cross(cc[:, 1] - cc[:, 0], cc[:, 2] - cc[:, 0]), axis=1).sum()
        rr *= np.sqrt(4.0 * PI / area)
    elif scale != "vertex":
        raise ValueError("scale must be 'vertex' or 'area'")
    V = c + rr * v
    return V, _orient_outward(V, f, c)


def cylinder_mesh(p0, p1, r, segments=64, length_segments=1, capped=True, scale="vertex"):
    """Prism approximating the cylinder of radius r with axis p0 -> p1: ``segments`` vertices per ring,
    ``length_segments`` + 1 rings, 2 triangles per side quad; with capped=True a centre vertex and a
    triangle fan closes each end (watertight: every directed edge has its reverse exactly once).
    All right-hand normals point OUTWARD (use ``flip`` for an inward-emitting tube).
    V = segments (length_segments + 1) (+ 2 if capped); T = 2 segments length_segments (+ 2 segments).

    scale: "vertex" (ring vertices on the circle), "area" (polygon area pi r^2) or "perimeter"
    (polygon perimeter 2 pi r: the right orientation-averaged width). Measured
    (F(prism) - F(cylinder)) / F for the element facing the middle (exact Lambert over the convex
    prism vs 2 Modest #15), 64 / 256 / 1024 segments:
      (h, l, r) = (2, 2, 1):   vertex -9.0e-4 / -5.6e-5 / -3.5e-6; area +2.0e-4 / +1.3e-5 / +8.2e-7;
                               perimeter -3.5e-4 / -2.2e-5 / -1.4e-6
      (h, l, r) = (10, 20, 1): vertex -4.9e-5 / -4.9e-6 / -2.1e-6; area +7.8e-4 / +4.7e-5 / +1.1e-6;
                               perimeter +3.6e-4 / +2.1e-5 / -5.0e-7
    (second order; the vertex-on-the-view-axis placement makes "vertex" lucky at large h)."""
    p0, p1 = _arr(p0, p1)
    ax = p1 - p0
    n = _unit(ax)
    u, w = _basis(n)  # u x w = n
    if scale == "vertex":
        R = float(r)
    elif scale == "area":
        R = float(equal_area_circumradius(r, segments))
    elif scale == "perimeter":
        R = float(r) * PI / (segments * np.sin(PI / segments))
    else:
        raise ValueError("scale must be 'vertex', 'area' or 'perimeter'")
    ang = 2.0 * PI * np.arange(segments) / segments
    ring = R * (np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * w)
    st = np.linspace(0.0, 1.0, length_segments + 1)
    V = (p0 + st[:, None, None] * ax + ring[None]).reshape(-1, 3)
    idx = np.arange(len(V)).reshape(length_segments + 1, segments)
    a = idx[:-1].ravel()
    b = np.roll(idx[:-1], -1, axis=1).ravel()
    c = np.roll(idx[1:], -1, axis=1).ravel()
    d = idx[1:].ravel()
    tris = [np.stack([a, b, c], 1), np.stack([a, c, d], 1)]
    if capped:
        c0 = len(V)
        c1 = len(V) + 1
        V = np.vstack([V, p0[None], p1[None]])
        j = idx[0]
        jn = np.roll(idx[0], -1)
        tris.append(np.stack([np.full(segments, c0), jn, j], 1))
        k = idx[-1]
        kn = np.roll(idx[-1], -1)
        tris.append(np.stack([np.full(segments, c1), k, kn], 1))
    return V, np.ascontiguousarray(np.concatenate(tris), dtype=np.int64)


def mesh_is_closed(vertices, triangles):
    """True when every directed edge occurs exactly once and its reverse exactly once."""
    t = np.asarray(triangles, dtype=np.int64)
    d = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    m = int(t.max()) + 1
    key = d[:, 0] * m + d[:, 1]
    rev = d[:, 1] * m + d[:, 0]
    uniq, counts = np.unique(key, return_counts=True)
    return bool((counts == 1).all() and np.isin(rev, uniq).all())


def signed_volume(vertices, triangles):
    """Signed enclosed volume (> 0 for outward right-hand normals)."""
    c = np.asarray(vertices, dtype=np.float64)[np.asarray(triangles)]
    return float(np.einsum("ij,ij->i", c[:, 0], np.cross(c[:, 1], c[:, 2])).sum() / 6.0)


# =====================================================================================================
# Test cases as geometry
# =====================================================================================================

class Case(NamedTuple):
    """One receiver element and one emitter.

    point (3,), normal (3,) unit: the receiver. polygons: list of (k,3) front-facing planar emitter
    polygons, or None for curved emitters. vertices (V,3), triangles (T,3): the emitter as a one-sided
    triangle mesh (front toward the receiver / outward), including non-emitting occluder triangles
    when emit_mask is given. exact: closed-form F of the IDEAL configuration. mesh_exact: exact F of
    the discretised geometry when known without occlusion (Lambert on the polygons/facets); equal to
    exact for rectangles. emit_mask: (T,) bool or None (all emit)."""
    point: np.ndarray
    normal: np.ndarray
    polygons: list | None
    vertices: np.ndarray
    triangles: np.ndarray
    exact: float
    mesh_exact: float | None
    note: str = ""
    emit_mask: np.ndarray | None = None


class Pair(NamedTuple):
    """Two one-sided emitter meshes facing each other (area -> area tests). F12 = F_{1->2},
    F21 = F_{2->1} (reciprocity A1 F12 = A2 F21), F22 the self factor of mesh 2 where meaningful."""
    vertices1: np.ndarray
    triangles1: np.ndarray
    vertices2: np.ndarray
    triangles2: np.ndarray
    F12: float
    F21: float
    F22: float | None = None
    note: str = ""


_O = np.zeros(3)
_Z = np.array([0.0, 0.0, 1.0])
_X = np.array([1.0, 0.0, 0.0])


def _poly_case(p, n, polys, exact, note, nx=1, ny=1, rect=None):
    if rect is not None:
        V, T = rectangle_mesh(*rect, nx=nx, ny=ny)
    else:
        parts = [polygon_mesh(q) for q in polys]
        V, T, _ = merge_meshes(*parts)
    mesh_exact = float(sum(lambert_polygon(p, n, q) for q in polys))
    return Case(p, n, polys, V, T, float(exact), mesh_exact, note)


# Horizon cases C1-C3, receiver at the origin: polygons crossing the receiver's plane must be clipped
# there (Baum, Rushmeier & Winget 1989). Polygons are front-facing (CCW seen from the receiver).
# "unclipped" is |signed Lambert sum| without horizon clipping (the wrong result), "clipped" the
# correct F.
HORIZON_CASES = {
    "C1": dict(point=_O.copy(), normal=_Z.copy(),
               polygon=np.array([[1.0, -0.5, -0.5], [1.0, -0.5, 0.5], [1.0, 0.5, 0.5], [1.0, 0.5, -0.5]]),
               unclipped=0.0, clipped=0.0278553824,
               note="unit square in x = 1, y, z in [-1/2, 1/2], half below the horizon; "
                    "clipped = 2 Modest#11(a=1/2, b=1/2, c=1); unclipped halves cancel exactly"),
    "C2": dict(point=_O.copy(), normal=np.array([np.sin(PI / 3), 0.0, np.cos(PI / 3)]),
               polygon=np.array([[-1.5, -0.5, 0.5], [-1.5, 0.5, 0.5], [0.5, 0.5, 0.5], [0.5, -0.5, 0.5]]),
               unclipped=0.2187046814, clipped=0.2893651944,
               note="normal tilted 60 deg; horizontal 2 x 1 emitter at z = 0.5, x in [-1.5, 0.5]"),
    "C3": dict(point=_O.copy(), normal=np.array([np.sin(PI / 3), 0.0, np.cos(PI / 3)]),
               polygon=np.array([[-2.0, -0.5, 0.5], [-2.0, 0.5, 0.5], [-1.0, 0.5, 0.5], [-1.0, -0.5, 0.5]]),
               unclipped=0.0280, clipped=0.0,
               note="x in [-2, -1]: wholly below the horizon; abs() of the unclipped sum gives 0.0280"),
}


def case_horizon(name):
    """Case for horizon test C1, C2 or C3 (exact = the value clipped at the horizon)."""
    d = HORIZON_CASES[name]
    poly = d["polygon"]
    return _poly_case(d["point"], d["normal"], [poly], d["clipped"], d["note"])


def case_disk(h, r, a=0.0, n_sides=256, equal_area=True):
    """Receiver at the origin, normal +z; disk of radius r in the plane z = h centred at (a, 0, h),
    front facing down (Modest #12 for a = 0, #13 otherwise). The disk is an n_sides-gon (equal-area by
    default); mesh_exact is the exact factor of that polygon, see ``disk_polygon_equal_area`` for the
    residual."""
    fn = disk_polygon_equal_area if equal_area else disk_polygon
    poly = fn([a, 0.0, h], -_Z, r, n_sides)
    exact = element_to_parallel_disk_offset(h, r, a)
    return _poly_case(_O.copy(), _Z.copy(), [poly], exact, f"disk h={h} r={r} a={a} n={n_sides}")


def case_rectangle_offset(x0, x1, y0, y1, c, nx=1, ny=1):
    """Receiver at the origin, normal +z; rectangle [x0,x1] x [y0,y1] in the plane z = c, front facing
    down (superposed Modest #10)."""
    corner = np.array([x0, y0, c], dtype=float)
    ea = np.array([x1 - x0, 0.0, 0.0])
    eb = np.array([0.0, y1 - y0, 0.0])
    poly = rectangle_polygon(corner, ea, eb, _O)
    exact = element_to_parallel_rectangle_offset(x0, x1, y0, y1, c)
    return _poly_case(_O.copy(), _Z.copy(), [poly], exact, f"rect [{x0},{x1}]x[{y0},{y1}] at z={c}",
                      nx, ny, rect=(corner, ea, eb, _O))


def case_rectangle_corner(a, b, c, nx=1, ny=1):
    """Modest #10 corner case: rectangle [0,a] x [0,b] at z = c, receiver at the origin, normal +z."""
    return case_rectangle_offset(0.0, a, 0.0, b, c, nx, ny)


def case_rectangle_centred(a, b, c, nx=1, ny=1):
    """Centred a x b rectangle at z = c, receiver at the origin, normal +z."""
    return case_rectangle_offset(-0.5 * a, 0.5 * a, -0.5 * b, 0.5 * b, c, nx, ny)


def case_tilted_rectangle(a, b, c, phi, nx=1, ny=1):
    """Hamilton-Morgan layout: receiver (0,0,c), normal +x; rectangle spanned by a (sin phi, 0, cos phi)
    and b (0,1,0) from the origin, front toward the receiver. phi in radians."""
    p = np.array([0.0, 0.0, c], dtype=float)
    ea = a * np.array([np.sin(phi), 0.0, np.cos(phi)])
    eb = np.array([0.0, b, 0.0])
    poly = rectangle_polygon(_O, ea, eb, p)
    exact = element_to_tilted_rectangle(a, b, c, phi)
    return _poly_case(p, _X.copy(), [poly], exact, f"tilted a={a} b={b} c={c} phi={phi}",
                      nx, ny, rect=(_O, ea, eb, p))


def case_perpendicular_rectangle(a, b, c, nx=1, ny=1):
    """Modest #11 layout: receiver (0,0,c), normal +x; rectangle [0,a] x [0,b] in the plane z = 0."""
    return case_tilted_rectangle(a, b, c, 0.5 * PI, nx, ny)._replace(
        exact=float(element_to_perpendicular_rectangle(a, b, c)))


def case_sphere(height, lateral, r=1.0, subdivisions=4, scale="vertex"):
    """Receiver at the origin, normal +z; icosphere (outward) of radius r centred at (lateral, 0, height)
    (Modest #19). mesh_exact is exact for the faceted (convex) mesh."""
    c = np.array([lateral, 0.0, height], dtype=float)
    V, T = sphere_mesh(c, r, subdivisions, scale)
    exact = float(element_to_sphere(height, lateral, r))
    me = lambert_mesh(_O, _Z, V, T)
    return Case(_O.copy(), _Z.copy(), None, V, T, exact, me,
                f"sphere height={height} lateral={lateral} r={r} s={subdivisions}")


def case_sphere_facing(h, r=1.0, subdivisions=4, scale="vertex"):
    """Modest #16: sphere centre on the receiver normal at distance h."""
    return case_sphere(h, 0.0, r, subdivisions, scale)


def case_sphere_tilted(h, phi, r=1.0, subdivisions=4, scale="vertex"):
    """Modest #18/#19: sphere centre at distance h, angle phi (radians) from the receiver normal."""
    return case_sphere(h * np.cos(phi), h * np.sin(phi), r, subdivisions, scale)


def case_sphere_edge_on(h, r=1.0, subdivisions=4, scale="vertex"):
    """Modest #17: sphere centre in the receiver's plane at distance h."""
    return case_sphere(0.0, h, r, subdivisions, scale)._replace(
        exact=float(element_to_sphere_edge_on(h, r)))


def case_cylinder_end_plane(h, l, r, segments=256, length_segments=8, capped=True, scale="perimeter"):
    """Modest #15: cylinder axis (0,0,0) -> (0,0,l), receiver (h,0,0) with normal -x (in the end plane
    z = 0). The caps are edge-on / back-facing and contribute 0."""
    V, T = cylinder_mesh([0, 0, 0], [0, 0, l], r, segments, length_segments, capped, scale)
    p = np.array([h, 0.0, 0.0])
    n = -_X
    return Case(p, n, None, V, T, float(element_to_cylinder_end_plane(h, l, r)), lambert_mesh(p, n, V, T),
                f"cylinder end plane h={h} l={l} r={r}")


def case_cylinder_middle(h, l, r, segments=256, length_segments=8, capped=True, scale="perimeter"):
    """2 Modest #15 (h, l/2, r): axis (0,0,-l/2) -> (0,0,l/2), receiver (h,0,0), normal -x."""
    V, T = cylinder_mesh([0, 0, -0.5 * l], [0, 0, 0.5 * l], r, segments, length_segments, capped, scale)
    p = np.array([h, 0.0, 0.0])
    n = -_X
    return Case(p, n, None, V, T, float(element_to_cylinder_middle(h, l, r)), lambert_mesh(p, n, V, T),
                f"cylinder middle h={h} l={l} r={r}")


def case_occluded_square(occluder_x=(0.1131, 0.6172), occluder_y=(-0.2315, 0.3534), occluder_z=0.5,
                         occluder_emits_backwards=False, n=1):
    """Occlusion: receiver at the origin, normal +z; one-sided emitting unit square [-1/2,1/2]^2 at z = 1
    facing down; a rectangular occluder at z = occluder_z. By default the occluder does not emit
    (emit_mask False); with occluder_emits_backwards=True it emits but faces AWAY from the receiver
    (its back is seen, which must block too). From the origin the occluder's shadow on z = 1 is the
    rectangle scaled by 1/occluder_z, so the exact F is F(square) - F(square ∩ shadow), both by
    superposed Modest #10. n: subdivisions per side of both meshes."""
    s = 1.0 / occluder_z
    ex = (max(-0.5, occluder_x[0] * s), min(0.5, occluder_x[1] * s))
    ey = (max(-0.5, occluder_y[0] * s), min(0.5, occluder_y[1] * s))
    exact = element_to_parallel_rectangle_offset(-0.5, 0.5, -0.5, 0.5, 1.0)
    if ex[1] > ex[0] and ey[1] > ey[0]:
        exact = exact - element_to_parallel_rectangle_offset(ex[0], ex[1], ey[0], ey[1], 1.0)
    em = rectangle_mesh([-0.5, -0.5, 1.0], [1, 0, 0], [0, 1, 0], _O, n, n)
    oc_corner = [occluder_x[0], occluder_y[0], occluder_z]
    oc_a = [occluder_x[1] - occluder_x[0], 0, 0]
    oc_b = [0, occluder_y[1] - occluder_y[0], 0]
    far = [0.0, 0.0, 2.0 * occluder_z]
    oc = rectangle_mesh(oc_corner, oc_a, oc_b, far if occluder_emits_backwards else _O, n, n)
    V, T, part = merge_meshes(em, oc)
    mask = (part == 0) | bool(occluder_emits_backwards)
    poly = rectangle_polygon([-0.5, -0.5, 1.0], [1, 0, 0], [0, 1, 0], _O)
    return Case(_O.copy(), _Z.copy(), [poly], V, T, float(exact), None,
                "unit square at z=1 partly hidden behind an occluder", mask)


def pair_parallel_rectangles(a, b, c, nx=1, ny=1):
    """Modest #38: A1 = [0,a] x [0,b] at z = 0 (front +z), A2 the same at z = c (front -z)."""
    m1 = rectangle_mesh([0, 0, 0], [a, 0, 0], [0, b, 0], [0, 0, c], nx, ny)
    m2 = rectangle_mesh([0, 0, c], [a, 0, 0], [0, b, 0], [0, 0, 0], nx, ny)
    F = float(parallel_rectangles(a, b, c))
    return Pair(*m1, *m2, F, F, None, "parallel opposed rectangles")


def pair_coaxial_disks(r1, r2, a, n_sides=256, equal_area=True):
    """Modest #40: disk r1 at z = 0 (front +z), disk r2 at z = a (front -z), as triangle fans."""
    m1 = disk_mesh([0, 0, 0], [0, 0, 1], r1, n_sides, equal_area)
    m2 = disk_mesh([0, 0, a], [0, 0, -1], r2, n_sides, equal_area)
    F12 = float(coaxial_disks(r1, r2, a))
    return Pair(*m1, *m2, F12, F12 * r1 * r1 / (r2 * r2), None, "coaxial disks")


def pair_perpendicular_rectangles(h, l, w, n1=1, n2=1):
    """Modest #39: A1 = [0,w] x [0,l] x {0} (front +z), A2 = {0} x [0,l] x [0,h] (front +x); shared
    edge along y. F12 = F_{1->2}, F21 = w F12 / h."""
    m1 = rectangle_mesh([0, 0, 0], [w, 0, 0], [0, l, 0], [w, 0, 1.0], n1, n1)
    m2 = rectangle_mesh([0, 0, 0], [0, 0, h], [0, l, 0], [1.0, 0, h], n2, n2)
    F12 = float(perpendicular_rectangles_common_edge(h, l, w))
    return Pair(*m1, *m2, F12, F12 * w / h, None, "perpendicular rectangles sharing an edge")


def pair_concentric_cylinders(r1, r2, h, segments=128, length_segments=8, scale="perimeter"):
    """Modest #45/#44: inner tube radius r1 (front OUTWARD), outer tube radius r2 (front INWARD, i.e.
    the flipped outward mesh), both open, axis z from 0 to h. F12 inner -> outer, F21 outer -> inner,
    F22 outer -> itself."""
    m1 = cylinder_mesh([0, 0, 0], [0, 0, h], r1, segments, length_segments, False, scale)
    m2 = flip(*cylinder_mesh([0, 0, 0], [0, 0, h], r2, segments, length_segments, False, scale))
    return Pair(*m1, *m2, float(concentric_cylinders_inner_to_outer(r1, r2, h)),
                float(concentric_cylinders_outer_to_inner(r1, r2, h)),
                float(concentric_cylinders_outer_to_itself(r1, r2, h)), "concentric cylinders")


def visible_tube_arc(h, l0, l1, r, m):
    """The part of a tube (axis z, radius r) visible from (h, 0, 0) as m facets between the tangent
    generators (exact silhouette: the polygon error is regular in 1/m^2, Richardson removes it)."""
    th = np.arccos(r / h)
    t = np.linspace(-th, th, m + 1)
    ring = np.stack([r * np.cos(t), r * np.sin(t)], 1)
    a0, a1 = ring[:-1], ring[1:]
    p00, p10 = np.column_stack([a0, np.full(m, l0)]), np.column_stack([a1, np.full(m, l0)])
    p01, p11 = np.column_stack([a0, np.full(m, l1)]), np.column_stack([a1, np.full(m, l1)])
    tris = np.concatenate([np.stack([p00, p10, p11], 1), np.stack([p00, p11, p01], 1)])
    nrm = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    flip = np.einsum("ij,ij->i", nrm, tris.mean(1) * [1, 1, 0]) < 0
    tris[flip] = tris[flip][:, ::-1]
    return tris
