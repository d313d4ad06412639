"""Parametric lamp, housing and desk meshes (metres), vectorised.

Lamp frame (every lamp here): the lamp axis is z, the base (where the tube ends enter the ballast
housing) is at the top and the tubes hang down, as in a pendant. The origin is on the lamp axis
(x = y = 0) at the mid-height of the tube mesh's bounding box, i.e. at the lamp's luminous centre,
so a desk "0.5 m below the lamp's centre" lies in the plane z = -0.5.

The lamp meshes are closed (watertight, every edge shared by two triangles with opposite
directions) unless built with capped=False (open tube ends), and their normals point outward. Tubes are swept circles (regular m-gons) along a
centreline with rotation-minimising frames, so they do not twist.

Tube geometry defaults are taken from manufacturers' datasheets of spiral and 3U compact
fluorescent lamps (GE Helix FLE12HLX T2: 46 mm diameter; Candex M74069: 50 mm; OSRAM DULUXSTAR
STICK 11 W: 41 mm) and the T-number tube sizes (T3 = 3/8 in, T4 = 1/2 in).
"""
from __future__ import annotations

import numpy as np

from .errors import SolverError
from .mesh import Mesh

# ---------------------------------------------------------------------------------------------
# tubes


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def _rotation_minimising_normals(points: np.ndarray, tangents: np.ndarray) -> np.ndarray:
    """Reference normals (K, 3) of rotation-minimising frames along a polyline.

    Double reflection method: W. Wang, B. Juttler, D. Zheng, Y. Liu, "Computation of rotation
    minimizing frames", ACM TOG 27(1), 2008, algorithm in section 4. The recurrence is sequential,
    so this loops over centreline points (a few hundred), never over triangles.
    """
    t0 = tangents[0]
    helper = np.eye(3)[int(np.argmin(np.abs(t0)))]  # the axis least aligned with t0
    r = _unit(np.cross(t0, helper))
    out = np.empty_like(points)
    out[0] = r
    v1s = points[1:] - points[:-1]
    for i in range(len(points) - 1):
        v1 = v1s[i]
        c1 = v1 @ v1
        r_l = r - (2.0 / c1) * (v1 @ r) * v1
        t_l = tangents[i] - (2.0 / c1) * (v1 @ tangents[i]) * v1
        v2 = tangents[i + 1] - t_l
        c2 = v2 @ v2
        r = r_l - (2.0 / c2) * (v2 @ r_l) * v2 if c2 > 1e-30 else r_l
        r = _unit(r - (r @ tangents[i + 1]) * tangents[i + 1])  # re-orthogonalise against drift
        out[i + 1] = r
    return out


def tube_mesh(centreline, radius: float, segments: int, capped: bool = True, name: str = "tube") -> Mesh:
    """A tube of circular cross-section (a regular `segments`-gon of circumradius `radius`) swept
    along an open polyline centreline (K, 3), K >= 2.

    Each centreline point carries one ring of vertices in the plane perpendicular to the mitred
    tangent (the normalised sum of the adjacent unit segment directions); rings are oriented by
    rotation-minimising frames. With capped=True both ends are closed by flat fans around a centre
    vertex, so the mesh is watertight. Normals point outward (away from the centreline, and along
    -tangent / +tangent on the start / end caps). Triangles: 2 * segments * (K - 1) on the side plus
    2 * segments on the caps.
    """
    c = np.asarray(centreline, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] != 3 or len(c) < 2:
        raise SolverError(f"{name}: centreline must have shape (K, 3) with K >= 2, got {c.shape}")
    if not np.isfinite(c).all():
        raise SolverError(f"{name}: centreline has NaN or infinite coordinates")
    if not (np.isfinite(radius) and radius > 0):
        raise SolverError(f"{name}: tube radius must be positive, got {radius}")
    segments = int(segments)
    if segments < 3:
        raise SolverError(f"{name}: a tube needs at least 3 segments around, got {segments}")
    seg = c[1:] - c[:-1]
    seg_len = np.linalg.norm(seg, axis=1)
    if (seg_len <= 1e-12 * max(1.0, float(np.abs(c).max()))).any():
        raise SolverError(f"{name}: centreline has repeated points")
    u = seg / seg_len[:, None]
    tangents = np.empty_like(c)
    tangents[0], tangents[-1] = u[0], u[-1]
    mitre = u[:-1] + u[1:]
    if (np.linalg.norm(mitre, axis=1) < 1e-9).any():
        raise SolverError(f"{name}: centreline folds back on itself")
    tangents[1:-1] = _unit(mitre)
    normal = _rotation_minimising_normals(c, tangents)
    binormal = np.cross(tangents, normal)  # (T, N, B) right-handed

    m, k = segments, len(c)
    theta = 2.0 * np.pi * np.arange(m) / m
    ring = (np.cos(theta)[None, :, None] * normal[:, None, :]
            + np.sin(theta)[None, :, None] * binormal[:, None, :])
    verts = (c[:, None, :] + radius * ring).reshape(-1, 3)

    # quad (a, b, c, d) = (ring k, j), (k, j+1), (k+1, j+1), (k+1, j). With the ring offset
    # cos(t) N + sin(t) B, (d/dt) x T points outward, so (a, b, c) and (a, c, d) face outward.
    kk = np.arange(k - 1)[:, None]
    jj = np.arange(m)[None, :]
    a = kk * m + jj
    b = kk * m + (jj + 1) % m
    cc = (kk + 1) * m + (jj + 1) % m
    d = (kk + 1) * m + jj
    side = np.concatenate([np.stack([a, b, cc], -1).reshape(-1, 3),
                           np.stack([a, cc, d], -1).reshape(-1, 3)])
    tris = [side]
    if capped:
        start, end = k * m, k * m + 1
        verts = np.concatenate([verts, c[[0, -1]]])
        j = np.arange(m)
        jn = (j + 1) % m
        tris.append(np.stack([np.full(m, start), jn, j], -1))  # normal -T at the start
        tris.append(np.stack([np.full(m, end), (k - 1) * m + j, (k - 1) * m + jn], -1))  # +T at the end
    return Mesh(np.ascontiguousarray(verts), np.concatenate(tris).astype(np.int64), None, name)


def merge_meshes(meshes, name: str = "mesh") -> Mesh:
    """One mesh holding all triangles of `meshes` (UVs dropped)."""
    verts, tris, base = [], [], 0
    for mesh in meshes:
        verts.append(mesh.vertices)
        tris.append(mesh.triangles + base)
        base += len(mesh.vertices)
    return Mesh(np.concatenate(verts), np.concatenate(tris), None, name)


def _resample(points: np.ndarray, n_segments: int) -> np.ndarray:
    """n_segments + 1 points equally spaced in arc length along a dense polyline."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    target = np.linspace(0.0, s[-1], n_segments + 1)
    return np.stack([np.interp(target, s, points[:, i]) for i in range(3)], axis=1)


def _polyline_length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def _centre_z(mesh: Mesh) -> float:
    return 0.5 * float(mesh.vertices[:, 2].min() + mesh.vertices[:, 2].max())


def _check_positive(**kw):
    for key, val in kw.items():
        if not (np.isfinite(val) and val > 0):
            raise SolverError(f"{key} must be positive, got {val}")


# ---------------------------------------------------------------------------------------------
# spiral CFL


def _spiral_raw(tube_diameter_m, helix_radius_m, turns_per_strand, spacing_m, lead_m, top_bend_radius_m,
                tip_dip_m, tip_reach, segments_per_turn):
    """Centreline of the double helix before recentring: the helix starts at z = 0."""
    _check_positive(tube_diameter_m=tube_diameter_m, helix_radius_m=helix_radius_m,
                    turns_per_strand=turns_per_strand, spacing_m=spacing_m,
                    top_bend_radius_m=top_bend_radius_m, tip_reach=tip_reach)
    if not (np.isfinite(lead_m) and lead_m >= 0) or not (np.isfinite(tip_dip_m) and tip_dip_m >= 0):
        raise SolverError("lead_m and tip_dip_m must be >= 0")
    r, big_r = 0.5 * tube_diameter_m, helix_radius_m
    if spacing_m <= tube_diameter_m:
        raise SolverError(f"adjacent spacing {spacing_m} m must exceed the tube diameter {tube_diameter_m} m")
    if big_r <= tube_diameter_m:
        raise SolverError(f"helix radius {big_r} m must exceed the tube diameter {tube_diameter_m} m")
    if top_bend_radius_m <= r:
        raise SolverError(f"top bend radius {top_bend_radius_m} m must exceed the tube radius {r} m")
    if int(segments_per_turn) < 6:
        raise SolverError(f"segments_per_turn must be >= 6, got {segments_per_turn}")
    pitch = 2.0 * spacing_m  # per strand: the two strands alternate, so adjacent turns are p/2 apart
    eps = pitch / (2.0 * np.pi * big_r)  # helix slope dz/d(arc) in the unrolled cylinder
    turn_len = np.hypot(2.0 * np.pi * big_r, pitch)
    ds = turn_len / int(segments_per_turn)

    # Strand A: angle phi in [0, 2 pi n], going down: (R cos phi, R sin phi, -p phi / 2 pi).
    n_helix = max(1, int(round(turns_per_strand * int(segments_per_turn))))
    phi = np.linspace(0.0, 2.0 * np.pi * turns_per_strand, n_helix + 1)
    helix = np.stack([big_r * np.cos(phi), big_r * np.sin(phi), -pitch * phi / (2.0 * np.pi)], 1)

    # Top: a vertical lead that bends into the helix. Drawn in the unrolled cylinder (u = R angle, z)
    # as a circular arc of radius rho from direction (0, -1) to the helix direction (cos a, -sin a),
    # then wrapped onto the cylinder, so the whole top stays on radius R (G1 join).
    alpha = np.arctan(eps)
    gamma = 0.5 * np.pi - alpha
    rho = top_bend_radius_m
    su, sz = -rho * (1.0 - np.cos(gamma)), rho * np.sin(gamma)
    n_arc = max(2, int(np.ceil(rho * gamma / ds)))
    psi = np.linspace(0.0, gamma, n_arc + 1)
    arc_u, arc_z = su + rho * (1.0 - np.cos(psi)), sz - rho * np.sin(psi)
    n_lead = max(1, int(np.ceil(lead_m / ds))) if lead_m > 0 else 0
    lead_z = np.linspace(sz + lead_m, sz, n_lead + 1)[:-1] if n_lead else np.zeros(0)
    top_u = np.concatenate([np.full(len(lead_z), su), arc_u[:-1]])
    top_z = np.concatenate([lead_z, arc_z[:-1]])
    top = np.stack([big_r * np.cos(top_u / big_r), big_r * np.sin(top_u / big_r), top_z], 1)

    # Tip: an S-shaped crossing under the axis from the end of strand A to the end of strand B
    # (diametrically opposite, same z). In a frame where A ends at (R, 0, z_e) heading (0, 1, -eps):
    # cubic Hermite x = R (4t^3 - 6t^2 + 1), y = k (2t^3 - 3t^2 + t), z = z_e - k eps t (1 - t)
    # - 16 D t^2 (1 - t)^2; the last term (zero slope at both ends) lowers the middle by D so the
    # crossing clears the last turns. It is symmetric under a half turn about z, as the lamp is.
    # Near t = 0 the distance from the axis is R^2 (1 - 12 t^2) + k^2 t^2 + ..., so k < sqrt(12) R
    # keeps the crossing inside the helix cylinder.
    k = tip_reach * big_r
    t = np.linspace(0.0, 0.5, 2001)
    z_end = helix[-1, 2]
    bend = np.stack([big_r * (4 * t**3 - 6 * t**2 + 1), k * (2 * t**3 - 3 * t**2 + t),
                     z_end - k * eps * t * (1 - t) - 16.0 * tip_dip_m * t**2 * (1 - t) ** 2], 1)
    end_angle = phi[-1]
    ca, sa = np.cos(end_angle), np.sin(end_angle)
    bend = np.stack([ca * bend[:, 0] - sa * bend[:, 1], sa * bend[:, 0] + ca * bend[:, 1], bend[:, 2]], 1)
    n_bend = max(2, int(np.ceil(_polyline_length(bend) / ds)))
    bend = _resample(bend, n_bend)

    half = np.concatenate([top, helix, bend[1:]])
    other = half[::-1][1:] * np.array([-1.0, -1.0, 1.0])  # strand B: A turned half a turn about z
    return np.concatenate([half, other])


def spiral_centreline(*, tube_diameter_m: float = 0.009, helix_radius_m: float = 0.020,
                      turns_per_strand: float = 2.5, spacing_m: float = 0.011, lead_m: float = 0.004,
                      top_bend_radius_m: float = 0.009, tip_dip_m: float = 0.010, tip_reach: float = 3.4,
                      segments_per_turn: int = 44, segments_around: int = 16) -> np.ndarray:
    """The (K, 3) centreline of spiral_cfl(...) with the same arguments, in the lamp frame."""
    raw = _spiral_raw(tube_diameter_m, helix_radius_m, turns_per_strand, spacing_m, lead_m,
                      top_bend_radius_m, tip_dip_m, tip_reach, segments_per_turn)
    mesh = tube_mesh(raw, 0.5 * tube_diameter_m, segments_around)
    return raw - np.array([0.0, 0.0, _centre_z(mesh)])


def spiral_cfl(*, tube_diameter_m: float = 0.009, helix_radius_m: float = 0.020,
               turns_per_strand: float = 2.5, spacing_m: float = 0.011, lead_m: float = 0.004,
               top_bend_radius_m: float = 0.009, tip_dip_m: float = 0.010, tip_reach: float = 3.4,
               segments_per_turn: int = 44, segments_around: int = 16, capped: bool = True,
               name: str = "spiral_cfl") -> Mesh:
    """A double-helix spiral CFL: one tube folded at the tip into two interleaved helical strands.

    helix_radius_m is the centreline radius; spacing_m the axial distance between adjacent turns
    (which alternate between the two strands, so each strand's pitch is 2 * spacing_m). The tube
    leaves the base vertically (lead_m straight, then an arc of radius top_bend_radius_m on the helix
    cylinder into the helix), makes turns_per_strand turns down, crosses under the axis in an
    S-shaped U-bend dipping tip_dip_m below the last turns (tip_reach sets how far it swings
    sideways, in helix radii; below sqrt(12) it stays inside the helix cylinder) and climbs back as
    the second strand. Both tube ends are capped flat at the top, in the plane where the ballast
    housing starts (z = mesh top). The tube is 0.73 m long with the defaults (0.64 m of helix).

    Defaults (a 15 W spiral as the datasheets above): 9 mm tube, 20 mm helix radius (49 mm outer diameter), 2.5 turns
    per strand, 11 mm spacing; 16 segments around and 44 per turn give 8,224 triangles.
    capped=False leaves both tube ends open (as CAD exports into a ballast often are).
    """
    raw = _spiral_raw(tube_diameter_m, helix_radius_m, turns_per_strand, spacing_m, lead_m,
                      top_bend_radius_m, tip_dip_m, tip_reach, segments_per_turn)
    mesh = tube_mesh(raw, 0.5 * tube_diameter_m, segments_around, capped=capped, name=name)
    return mesh.transformed(offset=(0.0, 0.0, -_centre_z(mesh)))


# ---------------------------------------------------------------------------------------------
# 3U stick CFL


def stick_centrelines(n_u: int = 3, *, tube_diameter_m: float = 0.012, leg_circle_radius_m: float = 0.0145,
                      leg_length_m: float = 0.070, segments_per_leg: int = 24,
                      segments_per_bend: int = 12) -> list[np.ndarray]:
    """The n_u U-tube centrelines of stick_lamp(n_u, ...), raw (legs from z = 0 down to -leg_length_m)."""
    _check_positive(tube_diameter_m=tube_diameter_m, leg_circle_radius_m=leg_circle_radius_m,
                    leg_length_m=leg_length_m)
    if int(n_u) < 1:
        raise SolverError(f"a stick lamp needs at least one U-tube, got {n_u}")
    step = np.pi / int(n_u)  # 2 n_u legs at equal steps on the circle
    bend_r = leg_circle_radius_m * np.sin(0.5 * step)  # half the distance between adjacent legs
    if bend_r <= 0.5 * tube_diameter_m:
        raise SolverError(f"legs on a {leg_circle_radius_m} m circle are too close for a "
                          f"{tube_diameter_m} m tube")
    if int(segments_per_leg) < 1 or int(segments_per_bend) < 2:
        raise SolverError("segments_per_leg must be >= 1 and segments_per_bend >= 2")
    z_leg = np.linspace(0.0, -leg_length_m, int(segments_per_leg) + 1)
    psi = np.linspace(0.0, np.pi, int(segments_per_bend) + 1)
    out = []
    for u in range(int(n_u)):  # tube u joins legs 2u and 2u + 1
        a0, a1 = step * (2 * u), step * (2 * u + 1)
        p0 = leg_circle_radius_m * np.array([np.cos(a0), np.sin(a0), 0.0])
        p1 = leg_circle_radius_m * np.array([np.cos(a1), np.sin(a1), 0.0])
        mid, e = 0.5 * (p0 + p1), (p0 - p1) / np.linalg.norm(p0 - p1)
        leg0 = p0 + z_leg[:, None] * np.array([0.0, 0.0, 1.0])
        # semicircle in the vertical plane of the two legs, below them
        arc = (mid + bend_r * np.cos(psi)[:, None] * e) + np.array([0.0, 0.0, -leg_length_m]) \
            - bend_r * np.sin(psi)[:, None] * np.array([0.0, 0.0, 1.0])
        leg1 = (p1 + z_leg[:, None] * np.array([0.0, 0.0, 1.0]))[::-1]
        out.append(np.concatenate([leg0, arc[1:-1], leg1]))
    return out


def stick_lamp(n_u: int = 3, *, tube_diameter_m: float = 0.012, leg_circle_radius_m: float = 0.0145,
               leg_length_m: float = 0.070, segments_per_leg: int = 24, segments_per_bend: int = 12,
               segments_around: int = 16, capped: bool = True, name: str = "stick") -> Mesh:
    """An n_u-U stick CFL: n_u U-tubes (2 n_u vertical legs at equal steps on a circle of radius
    leg_circle_radius_m); each U joins two adjacent legs by a semicircular bend at the lamp's tip
    (the bottom in this pendant frame). The leg ends at the base (top) are capped flat, or left
    open with capped=False."""
    tubes = [tube_mesh(c, 0.5 * tube_diameter_m, segments_around, capped=capped, name=name)
             for c in stick_centrelines(n_u, tube_diameter_m=tube_diameter_m,
                                        leg_circle_radius_m=leg_circle_radius_m,
                                        leg_length_m=leg_length_m, segments_per_leg=segments_per_leg,
                                        segments_per_bend=segments_per_bend)]
    mesh = merge_meshes(tubes, name=name)
    return mesh.transformed(offset=(0.0, 0.0, -_centre_z(mesh)))


def stick_3u_centrelines(*, tube_diameter_m: float = 0.012, leg_circle_radius_m: float = 0.0145,
                         leg_length_m: float = 0.070, segments_per_leg: int = 24,
                         segments_per_bend: int = 12) -> list[np.ndarray]:
    """The three U-tube centrelines of stick_3u(...), raw (legs from z = 0 down to -leg_length_m)."""
    return stick_centrelines(3, tube_diameter_m=tube_diameter_m, leg_circle_radius_m=leg_circle_radius_m,
                             leg_length_m=leg_length_m, segments_per_leg=segments_per_leg,
                             segments_per_bend=segments_per_bend)


def stick_3u(*, tube_diameter_m: float = 0.012, leg_circle_radius_m: float = 0.0145,
             leg_length_m: float = 0.070, segments_per_leg: int = 24, segments_per_bend: int = 12,
             segments_around: int = 16, capped: bool = True, name: str = "stick_3u") -> Mesh:
    """A 3U stick CFL: three U-tubes (six vertical legs) of T4 tube on a circle.

    Legs (straight length leg_length_m) stand at 60 degree steps on a circle of radius
    leg_circle_radius_m; each U joins two adjacent legs by a semicircular bend at the lamp's tip
    (the end away from the base, so the bottom in this pendant frame); the leg ends are capped flat
    at the base (top). Defaults (T4 legs, as the datasheets above): 12 mm tube, 14.5 mm circle (41 mm overall
    diameter, as the OSRAM DULUXSTAR STICK 11 W), 70 mm legs; 5,856 triangles.
    """
    return stick_lamp(3, tube_diameter_m=tube_diameter_m, leg_circle_radius_m=leg_circle_radius_m,
                      leg_length_m=leg_length_m, segments_per_leg=segments_per_leg,
                      segments_per_bend=segments_per_bend, segments_around=segments_around,
                      capped=capped, name=name)


# ---------------------------------------------------------------------------------------------
# the lamp zoo: the benchmark's and the tests' lamps beyond the bundled spiral


def lying(mesh: Mesh) -> Mesh:
    """The lamp turned onto its side: its axis (z) turned 90 degrees about x to lie along -y,
    about its centre (the origin of the lamp frame), (x, y, z) -> (x, -z, y)."""
    v = mesh.vertices
    return Mesh(np.stack([v[:, 0], -v[:, 2], v[:, 1]], 1), mesh.triangles, None, mesh.name)


def cad_export(mesh: Mesh, decimals: int = 3) -> Mesh:
    """The mesh as a CAD export into an STL-like file would give it back, in metres: vertices
    written in millimetres rounded to `decimals` places (1 micrometre by default) and not shared
    between triangles (a triangle soup, each triangle its own three vertices)."""
    mm = np.round(mesh.corners.reshape(-1, 3) * 1000.0, int(decimals))
    return Mesh(mm / 1000.0, np.arange(len(mm), dtype=np.int64).reshape(-1, 3), None, mesh.name)


_COARSE_STICK = dict(segments_per_leg=8, segments_per_bend=6, segments_around=8)
_FINE_STICK = dict(segments_per_leg=32, segments_per_bend=16, segments_around=24)
_COARSE_SPIRAL = dict(segments_per_turn=22, segments_around=8)
_FINE_SPIRAL = dict(segments_per_turn=60, segments_around=24)
# 2U: 4 legs on an 11 mm circle (a 15.6 mm leg pitch); 4U: 8 legs on a 19 mm circle (14.5 mm pitch)
_2U = dict(leg_circle_radius_m=0.011, leg_length_m=0.060)
_4U = dict(leg_circle_radius_m=0.019, leg_length_m=0.080)


def _named(make, name):
    def build():
        m = make()
        return Mesh(m.vertices, m.triangles, None, name)
    build.__name__ = name
    return build


_ZOO_MAKERS = {
    "stick_2u": lambda: stick_lamp(2, **_2U),
    "stick_3u": lambda: stick_lamp(3),
    "stick_4u": lambda: stick_lamp(4, **_4U),
    "stick_2u_open_coarse": lambda: stick_lamp(2, capped=False, **_2U, **_COARSE_STICK),
    "stick_3u_open": lambda: stick_lamp(3, capped=False),
    "stick_4u_open_fine": lambda: stick_lamp(4, capped=False, **_4U, **_FINE_STICK),
    "stick_3u_side": lambda: lying(stick_lamp(3)),
    "stick_3u_open_cad_mm": lambda: cad_export(stick_lamp(3, capped=False)),
    "spiral_2t_p20": lambda: spiral_cfl(turns_per_strand=2.0, spacing_m=0.010),
    "spiral_2p5": lambda: spiral_cfl(),
    "spiral_3t_p26": lambda: spiral_cfl(turns_per_strand=3.0, spacing_m=0.013),
    "spiral_4t_p20_coarse": lambda: spiral_cfl(turns_per_strand=4.0, spacing_m=0.010, **_COARSE_SPIRAL),
    "spiral_2p5_open": lambda: spiral_cfl(capped=False),
    "spiral_3t_p22_open_fine": lambda: spiral_cfl(turns_per_strand=3.0, capped=False, **_FINE_SPIRAL),
    "spiral_2p5_side": lambda: lying(spiral_cfl()),
    "spiral_2p5_open_cad_mm": lambda: cad_export(spiral_cfl(capped=False)),
}
# name -> constructor (no arguments) of a lamp mesh in metres, in the lamp frame (centre at the
# origin; upright ones hang along -z, "_side" ones lie along y). Names say: the kind (stick_nU,
# spiral_<turns per strand>t_p<strand pitch in mm>), "_open" for uncapped tube ends, "_coarse" /
# "_fine" for the tessellation (default: 16 around), "_cad_mm" for a millimetre triangle soup
# (cad_export) and "_side" for a lamp lying on its side.
ZOO = {name: _named(make, name) for name, make in _ZOO_MAKERS.items()}


# ---------------------------------------------------------------------------------------------
# ballast housing, desk


def ballast_housing(bottom_z_m: float, *, bottom_radius_m: float = 0.025, top_radius_m: float = 0.016,
                    height_m: float = 0.032, segments: int = 48, name: str = "ballast") -> Mesh:
    """A closed truncated cone on the lamp axis (an occluder): bottom disc of bottom_radius_m at
    z = bottom_z_m, top disc of top_radius_m at bottom_z_m + height_m (equal radii: a cylinder).
    To seat it on a lamp, pass bottom_z_m = lamp.vertices[:, 2].max(). 4 * segments triangles."""
    _check_positive(bottom_radius_m=bottom_radius_m, top_radius_m=top_radius_m, height_m=height_m)
    if int(segments) < 3:
        raise SolverError(f"segments must be >= 3, got {segments}")
    m = int(segments)
    th = 2.0 * np.pi * np.arange(m) / m
    ring = np.stack([np.cos(th), np.sin(th), np.zeros(m)], 1)
    bottom = ring * bottom_radius_m + np.array([0.0, 0.0, bottom_z_m])
    top = ring * top_radius_m + np.array([0.0, 0.0, bottom_z_m + height_m])
    verts = np.concatenate([bottom, top, [[0.0, 0.0, bottom_z_m], [0.0, 0.0, bottom_z_m + height_m]]])
    j = np.arange(m)
    jn = (j + 1) % m
    side = np.concatenate([np.stack([j, jn, m + jn], -1), np.stack([j, m + jn, m + j], -1)])
    caps = np.concatenate([np.stack([np.full(m, 2 * m), jn, j], -1),            # bottom, normal -z
                           np.stack([np.full(m, 2 * m + 1), m + j, m + jn], -1)])  # top, +z
    return Mesh(verts, np.concatenate([side, caps]).astype(np.int64), None, name)


def box(lo, hi, inward: bool = False, name: str = "box") -> Mesh:
    """A closed axis-aligned box [lo, hi] (metres) of 12 triangles, normals outward, or inward for
    a room seen from inside."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], float)
    quads = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [2, 3, 7, 6], [1, 2, 6, 5], [0, 4, 7, 3]]
    t = np.array([tri for q in quads for tri in ([q[0], q[1], q[2]], [q[0], q[2], q[3]])])
    return Mesh(v, np.ascontiguousarray(t[:, ::-1] if inward else t), None, name)


def desk(width_m: float = 1.0, depth_m: float = 0.6, z_m: float = -0.5, *, centre_xy=(0.0, 0.0),
         quads=(2, 2), name: str = "desk") -> Mesh:
    """A horizontal receiver rectangle (width along x, depth along y) at height z_m, normal +z, cut
    into quads[0] x quads[1] quads of two triangles. Per-corner UVs cover [0, 1]^2:
    u = (x - x_min) / width, v = (y - y_min) / depth."""
    _check_positive(width_m=width_m, depth_m=depth_m)
    nx, ny = int(quads[0]), int(quads[1])
    if nx < 1 or ny < 1:
        raise SolverError(f"quads must be >= 1, got {quads}")
    u, v = np.meshgrid(np.linspace(0.0, 1.0, nx + 1), np.linspace(0.0, 1.0, ny + 1), indexing="xy")
    uv_v = np.stack([u.ravel(), v.ravel()], 1)  # vertex index = j * (nx + 1) + i
    x0 = centre_xy[0] - 0.5 * width_m
    y0 = centre_xy[1] - 0.5 * depth_m
    verts = np.stack([x0 + width_m * uv_v[:, 0], y0 + depth_m * uv_v[:, 1], np.full(len(uv_v), z_m)], 1)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
    a = (j * (nx + 1) + i).ravel()
    b, c, d = a + 1, a + nx + 2, a + nx + 1  # counter-clockwise seen from above: normal +z
    tris = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int64)
    return Mesh(verts, tris, uv_v[tris], name)


def desk_grid_points(width_m: float = 1.0, depth_m: float = 0.6, z_m: float = -0.5, *,
                     nx: int = 21, ny: int = 21, centre_xy=(0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """(points (nx*ny, 3), normals (nx*ny, 3)) at the centres of an nx x ny grid of equal cells over
    the desk (calculation points at cell centres, as in EN 12464-1 / CIE grids), normals +z.
    Order: x varies fastest, then y."""
    _check_positive(width_m=width_m, depth_m=depth_m)
    if int(nx) < 1 or int(ny) < 1:
        raise SolverError(f"nx and ny must be >= 1, got {nx}, {ny}")
    xs = centre_xy[0] - 0.5 * width_m + width_m * (np.arange(nx) + 0.5) / nx
    ys = centre_xy[1] - 0.5 * depth_m + depth_m * (np.arange(ny) + 0.5) / ny
    gx, gy = np.meshgrid(xs, ys, indexing="xy")
    pts = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, float(z_m))], 1)
    nrm = np.zeros_like(pts)
    nrm[:, 2] = 1.0
    return pts, nrm
