"""Parametric lamp meshes: topology, orientation, areas, dimensions against the datasheets
(GE Helix FLE12HLX, Candex M74069, OSRAM DULUXSTAR STICK: solver/core/lamps.py's docstring)."""
import numpy as np
import pytest

from solver.core.errors import SolverError
from solver.core.lamps import (ZOO, ballast_housing, cad_export, desk, desk_grid_points, lying, spiral_centreline,
                          spiral_cfl, stick_3u, stick_3u_centrelines, stick_centrelines, stick_lamp, tube_mesh)
from solver.core.mesh import is_closed, orientation, triangle_geometry


def area(mesh):
    return float(triangle_geometry(mesh.corners)[2].sum())


def polyline_length(c):
    return float(np.linalg.norm(np.diff(c, axis=0), axis=1).sum())


def turning_angles(c):
    u = np.diff(c, axis=0)
    u /= np.linalg.norm(u, axis=1)[:, None]
    return np.arccos(np.clip((u[:-1] * u[1:]).sum(1), -1.0, 1.0))


def polygon_area(m, r):
    """Area of a regular m-gon of circumradius r: (m / 2) r^2 sin(2 pi / m)."""
    return 0.5 * m * r * r * np.sin(2 * np.pi / m)


def min_curvature_radius(c):
    """Smallest circumradius of consecutive point triples (discrete radius of curvature)."""
    a, b, d = c[:-2], c[1:-1], c[2:]
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (b - a, d - b, d - a))
    twice = np.linalg.norm(np.cross(b - a, d - a), axis=1)
    with np.errstate(divide="ignore"):
        return float((la * lb * lc / (2 * twice)).min())


def min_clearance(c, min_separation):
    """Smallest distance between centreline points more than min_separation apart along the curve."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(c, axis=0), axis=1))])
    d = np.linalg.norm(c[:, None] - c[None], axis=-1)
    return float(d[np.abs(s[:, None] - s[None]) > min_separation].min())


# ---------------------------------------------------------------------------------------------
# tube_mesh


def test_straight_tube_is_an_exact_prism():
    m, r, length = 12, 0.01, 0.3
    c = np.stack([np.zeros(7), np.zeros(7), np.linspace(0, length, 7)], 1)
    mesh = tube_mesh(c, r, m)
    assert is_closed(mesh) and orientation(mesh) == "outward"
    assert len(mesh.triangles) == 2 * m * (len(c) - 1) + 2 * m
    # side: m rectangles of chord 2 r sin(pi / m) by length; caps: two regular m-gons
    expected = m * 2 * r * np.sin(np.pi / m) * length + 2 * polygon_area(m, r)
    assert area(mesh) == pytest.approx(expected, rel=1e-12)
    # no twist along a straight line: every ring is ring 0 translated
    rings = mesh.vertices[:len(c) * m].reshape(len(c), m, 3) - c[:, None, :]
    assert np.allclose(rings, rings[0], atol=1e-15)


def test_open_tube_has_no_caps_and_is_not_closed():
    c = np.stack([np.linspace(0, 1, 5), np.zeros(5), np.zeros(5)], 1)
    mesh = tube_mesh(c, 0.1, 8, capped=False)
    assert len(mesh.triangles) == 2 * 8 * 4
    assert not is_closed(mesh)


def test_bent_tube_area_and_rotation_minimising_frames():
    """A quarter torus: the side area of the polygonal tube is that of the prism over the centreline
    polyline, 2 m r sin(pi/m) * L, less at most beta^2 / 8 (beta: the turning angle between
    segments; the quads are isosceles trapezoids whose legs lean by ~beta / 2); so relative to the
    smooth tube 2 pi r L it is m sin(pi/m) / pi (= 0.99359 for m = 16) within beta^2 / 8."""
    m, r, big = 16, 0.01, 0.05
    phi = np.linspace(0, np.pi / 2, 25)
    c = np.stack([big * np.cos(phi), big * np.sin(phi), np.zeros_like(phi)], 1)
    mesh = tube_mesh(c, r, m)
    assert is_closed(mesh) and orientation(mesh) == "outward"
    side = area(mesh) - 2 * polygon_area(m, r)
    prism = 2 * m * r * np.sin(np.pi / m) * polyline_length(c)
    beta = turning_angles(c).max()
    assert 1 - beta**2 / 8 <= side / prism <= 1 + 1e-9
    smooth = 2 * np.pi * r * (big * np.pi / 2)
    assert side / smooth == pytest.approx(m * np.sin(np.pi / m) / np.pi, abs=beta**2 / 8 + 1e-3)
    # planar centreline: rotation-minimising frames keep each ring's orientation relative to the
    # plane, so the first ring vertex keeps a constant height
    rings = mesh.vertices[:len(c) * m].reshape(len(c), m, 3)
    assert np.ptp(rings[:, 0, 2]) < 1e-12


def test_helix_frames_do_not_twist():
    """Between consecutive rings the reference normal n_k+1 has a component along b_k only of
    second order in the turning angle (a rotation about an axis normal to the tangent); the Frenet
    frame of this helix would twist by torsion * ds = 0.025 rad per segment, > 0.5 beta^2 = 0.01."""
    m, r = 16, 0.0045
    big, p = 0.02, 0.022 / (2 * np.pi)
    phi = np.linspace(0, 4 * np.pi, 89)
    c = np.stack([big * np.cos(phi), big * np.sin(phi), -p * phi], 1)
    mesh = tube_mesh(c, r, m)
    rings = mesh.vertices[:len(c) * m].reshape(len(c), m, 3)
    n = (rings[:, 0] - c) / r
    b = (rings[:, m // 4] - c) / r  # theta = pi / 2: the binormal direction
    beta = turning_angles(c).max()
    assert np.abs((n[1:] * b[:-1]).sum(1)).max() <= 0.5 * beta**2
    torsion_ds = p / (big**2 + p**2) * np.linalg.norm(c[1] - c[0])
    assert torsion_ds > 0.5 * beta**2  # the test could tell a twisting frame apart


@pytest.mark.parametrize("bad", [
    dict(centreline=np.zeros((1, 3))),
    dict(centreline=np.zeros((3, 3))),  # repeated points
    dict(centreline=np.array([[0, 0, 0], [1, 0, 0.0], [0, 0, 0]])),  # folds back
    dict(radius=0.0),
    dict(segments=2),
    dict(centreline=np.array([[0, 0, 0], [np.nan, 0, 1.0]])),
])
def test_tube_mesh_rejects_bad_input(bad):
    kw = dict(centreline=np.array([[0, 0, 0], [0, 0, 1.0]]), radius=0.1, segments=8)
    kw.update(bad)
    with pytest.raises(SolverError):
        tube_mesh(kw["centreline"], kw["radius"], kw["segments"])


# ---------------------------------------------------------------------------------------------
# spiral CFL


@pytest.fixture(scope="module")
def spiral():
    return spiral_cfl()


def test_spiral_topology_and_triangle_count(spiral):
    assert is_closed(spiral)
    assert orientation(spiral) == "outward"
    k = len(spiral_centreline())
    assert len(spiral.triangles) == 2 * 16 * (k - 1) + 2 * 16
    assert 7_500 <= len(spiral.triangles) <= 9_000  # "about 8,000"


def test_spiral_area_is_the_tube_area(spiral):
    c = spiral_centreline()
    m, r = 16, 0.0045
    side = area(spiral) - 2 * polygon_area(m, r)
    prism = 2 * m * r * np.sin(np.pi / m) * polyline_length(c)
    assert 1 - turning_angles(c).max() ** 2 / 8 <= side / prism <= 1 + 1e-6
    assert side / (2 * np.pi * r * polyline_length(c)) == pytest.approx(
        m * np.sin(np.pi / m) / np.pi, abs=2e-3)


def test_spiral_dimensions_match_datasheets(spiral):
    lo, hi = spiral.vertices.min(0), spiral.vertices.max(0)
    # outer diameter: GE Helix 46 mm, Candex 50 mm (their datasheets); 2 (R + r) = 49 mm
    assert 0.046 <= hi[0] - lo[0] <= 0.050 and 0.046 <= hi[1] - lo[1] <= 0.050
    assert np.hypot(spiral.vertices[:, 0], spiral.vertices[:, 1]).max() <= 0.0245 + 1e-9
    # 2.5 turns per strand at 2 x 11 mm pitch: 55 mm of helix, in the 50-60 mm of section 5.3
    helix_height = 2.5 * 2 * 0.011
    assert 0.050 <= helix_height <= 0.060
    tube_height = hi[2] - lo[2]
    assert helix_height < tube_height < helix_height + 0.040
    # with the 32 mm ballast housing the lamp is 100-120 mm long (section 5.3)
    housing = ballast_housing(hi[2])
    total = housing.vertices[:, 2].max() - lo[2]
    assert 0.100 <= total <= 0.120
    # origin: on the axis, at the middle of the tubes' height
    assert lo[2] == pytest.approx(-hi[2], abs=1e-12)
    # tube length: 5 helix turns of sqrt((2 pi R)^2 + p^2) plus the tip bend and the two leads
    helix_len = 5 * np.hypot(2 * np.pi * 0.020, 0.022)
    length = polyline_length(spiral_centreline())
    assert helix_len < length < helix_len + 0.12


def test_spiral_tube_does_not_touch_itself():
    c = spiral_centreline()
    d = 0.009
    assert min_clearance(c, np.pi * d) > 1.1 * d  # adjacent turns: 11 mm x cos(helix angle)
    assert min_curvature_radius(c) > 1.4 * d / 2  # the swept rings do not fold on the inner side


def test_spiral_is_symmetric_under_a_half_turn():
    c = spiral_centreline()
    assert np.allclose(c[::-1] * np.array([-1, -1, 1]), c, atol=1e-12)


def test_spiral_resolution_knobs():
    coarse = spiral_cfl(segments_around=8, segments_per_turn=16)
    assert is_closed(coarse) and orientation(coarse) == "outward"
    k = len(spiral_centreline(segments_around=8, segments_per_turn=16))
    assert len(coarse.triangles) == 2 * 8 * (k - 1) + 2 * 8
    assert len(coarse.triangles) < 2_000


@pytest.mark.parametrize("bad", [dict(spacing_m=0.008), dict(helix_radius_m=0.005), dict(tube_diameter_m=-1),
                                 dict(segments_per_turn=3), dict(top_bend_radius_m=0.004)])
def test_spiral_rejects_impossible_geometry(bad):
    with pytest.raises(SolverError):
        spiral_cfl(**bad)


# ---------------------------------------------------------------------------------------------
# 3U stick, housing, desk


def test_stick_3u():
    mesh = stick_3u()
    assert is_closed(mesh) and orientation(mesh) == "outward"
    # three U-tubes of (24 + 12 + 24) segments, 16 around, capped: 3 x (2 x 16 x 60 + 32)
    assert len(mesh.triangles) == 3 * (2 * 16 * 60 + 32) == 5856
    lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
    # OSRAM DULUXSTAR STICK 11 W: diameter 41 mm = 2 (14.5 + 6) mm across two opposite legs
    # (the 16-gon rings reach r cos(pi/16) in x, not r)
    assert 0.041 - 2 * 0.006 * (1 - np.cos(np.pi / 16)) - 1e-9 <= hi[0] - lo[0] <= 0.041 + 1e-9
    # legs 70 mm + bend radius 7.25 mm + tube radius 6 mm
    assert hi[2] - lo[2] == pytest.approx(0.070 + 0.00725 + 0.006, abs=1e-4)
    cls = stick_3u_centrelines()
    for c in cls:
        assert min_curvature_radius(c) == pytest.approx(0.00725, rel=1e-6)
    # adjacent legs of different U-tubes 14.5 mm apart > 12 mm diameter: tubes do not touch
    allc = np.concatenate(cls)
    owner = np.repeat(np.arange(3), [len(c) for c in cls])
    d = np.linalg.norm(allc[:, None] - allc[None], axis=-1)
    assert d[owner[:, None] != owner[None]].min() > 0.012
    m, r = 16, 0.006
    side = area(mesh) - 6 * polygon_area(m, r)
    prism = 2 * m * r * np.sin(np.pi / m) * sum(polyline_length(c) for c in cls)
    assert 1 - turning_angles(cls[0]).max() ** 2 / 8 <= side / prism <= 1 + 1e-9


@pytest.mark.parametrize("n_u, kw", [(2, dict(leg_circle_radius_m=0.011)), (4, dict(leg_circle_radius_m=0.019))])
def test_stick_lamps_of_2u_and_4u(n_u, kw):
    mesh = stick_lamp(n_u, **kw)
    assert is_closed(mesh) and orientation(mesh) == "outward"
    assert len(mesh.triangles) == n_u * (2 * 16 * 60 + 32)
    cls = stick_centrelines(n_u, **kw)
    # 2 n_u legs at equal steps: adjacent legs (of different tubes too) 2 R sin(pi / (2 n_u)) apart
    tops = np.array([[c[0], c[-1]] for c in cls]).reshape(-1, 3)
    ang = np.sort(np.arctan2(tops[:, 1], tops[:, 0]) % (2 * np.pi))
    assert np.diff(ang) == pytest.approx(np.full(2 * n_u - 1, np.pi / n_u), abs=1e-12)
    bend = kw["leg_circle_radius_m"] * np.sin(np.pi / (2 * n_u))
    for c in cls:
        assert min_curvature_radius(c) == pytest.approx(bend, rel=1e-6)
    allc = np.concatenate(cls)
    owner = np.repeat(np.arange(n_u), [len(c) for c in cls])
    d = np.linalg.norm(allc[:, None] - allc[None], axis=-1)
    assert d[owner[:, None] != owner[None]].min() > 0.012  # tubes do not touch


def test_open_lamps_lose_exactly_their_caps():
    for closed, open_ in ((stick_lamp(3), stick_lamp(3, capped=False)),
                          (spiral_cfl(), spiral_cfl(capped=False))):
        assert is_closed(closed) and not is_closed(open_)
        caps = len(closed.triangles) - len(open_.triangles)
        assert caps == (6 if len(closed.triangles) == 5856 else 2) * 16
        # the side walls are the same triangles: the areas differ by the caps' 16-gons
        n_caps = caps // 16
        r = 0.006 if n_caps == 6 else 0.0045
        assert area(closed) - area(open_) == pytest.approx(n_caps * polygon_area(16, r), rel=1e-9)


def test_lying_turns_the_axis_about_the_centre():
    m = spiral_cfl(segments_around=6, segments_per_turn=12)
    s = lying(m)
    assert np.allclose(s.vertices[:, 0], m.vertices[:, 0])
    assert np.allclose(s.vertices[:, 1], -m.vertices[:, 2]) and np.allclose(s.vertices[:, 2], m.vertices[:, 1])
    assert area(s) == pytest.approx(area(m), rel=1e-12) and orientation(s) == "outward"


def test_cad_export_is_a_rounded_millimetre_soup():
    m = stick_3u(segments_per_leg=4, segments_per_bend=4, segments_around=8)
    c = cad_export(m)
    assert len(c.vertices) == 3 * len(m.triangles)  # nothing shared
    assert np.abs(c.corners - m.corners).max() <= 0.5e-6 + 1e-15  # rounded to 1 um
    assert np.abs(c.vertices * 1000 - np.round(c.vertices * 1000, 3)).max() < 1e-9
    assert is_closed(c)  # identical positions weld back into the watertight mesh


def test_zoo_lamps_are_what_their_names_say():
    assert len(ZOO) >= 12
    for name, make in ZOO.items():
        m = make()
        assert m.name == name
        assert is_closed(m) == ("_open" not in name), name
        assert orientation(m) == "outward", name
        lo, hi = m.vertices.min(0), m.vertices.max(0)
        ext = hi - lo
        long_axis = 1 if name.endswith("_side") else 2
        assert int(np.argmax(ext)) == long_axis, name  # the tubes run along the lamp's axis
        assert abs(lo[long_axis] + hi[long_axis]) < 1e-5, name  # centred on the luminous centre
        assert 0.03 < ext.max() < 0.12 and 0.03 < ext.min() < 0.06, name  # CFL sizes, in metres
        around = 8 if "coarse" in name else 24 if "fine" in name else 16
        edges = np.linalg.norm(m.corners[:, 1] - m.corners[:, 0], axis=1)
        assert np.median(edges) < (0.04 if around == 8 else 0.02), name
    for kind in ("stick_2u", "stick_3u", "stick_4u", "spiral_2t", "spiral_3t", "spiral_4t"):
        assert any(n.startswith(kind) for n in ZOO), kind
    for tag in ("_open", "_coarse", "_fine", "_side", "_cad_mm"):
        assert any(tag in n for n in ZOO), tag


def test_ballast_housing_is_an_exact_frustum():
    m, rb, rt, h, z0 = 48, 0.025, 0.016, 0.032, 0.04
    mesh = ballast_housing(z0, bottom_radius_m=rb, top_radius_m=rt, height_m=h, segments=m)
    assert is_closed(mesh) and orientation(mesh) == "outward"
    assert len(mesh.triangles) == 4 * m
    # m isosceles trapezoids: parallel sides 2 r sin(pi/m), height over the apothem difference
    s = np.sin(np.pi / m)
    slant = np.hypot(h, (rb - rt) * np.cos(np.pi / m))
    expected = m * (rb + rt) * s * slant + polygon_area(m, rb) + polygon_area(m, rt)
    assert area(mesh) == pytest.approx(expected, rel=1e-12)
    assert mesh.vertices[:, 2].min() == z0 and mesh.vertices[:, 2].max() == pytest.approx(z0 + h)


def test_desk_mesh_and_uvs():
    mesh = desk(1.0, 0.6, -0.5, quads=(3, 2))
    cen, nrm, a = triangle_geometry(mesh.corners)
    assert len(mesh.triangles) == 12
    assert a.sum() == pytest.approx(0.6, rel=1e-12)
    assert np.allclose(nrm, [0, 0, 1])
    assert np.allclose(mesh.vertices[:, 2], -0.5)
    c = mesh.corners
    assert np.allclose(mesh.uv[..., 0], c[..., 0] + 0.5) and np.allclose(mesh.uv[..., 1], (c[..., 1] + 0.3) / 0.6)
    # UV triangles tile [0, 1]^2 exactly: their areas add up to 1
    e1, e2 = mesh.uv[:, 1] - mesh.uv[:, 0], mesh.uv[:, 2] - mesh.uv[:, 0]
    uv_area = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    assert (uv_area > 0).all() and uv_area.sum() == pytest.approx(1.0)
    assert mesh.uv.min() == 0.0 and mesh.uv.max() == 1.0


def test_desk_grid_points():
    pts, nrm = desk_grid_points(1.0, 0.6, -0.5, nx=21, ny=21)
    assert pts.shape == (441, 3) and nrm.shape == (441, 3)
    assert np.allclose(nrm, [0, 0, 1])
    # cell centres: the first point is half a cell in from the corner, x varies fastest
    assert pts[0] == pytest.approx([-0.5 + 0.5 / 21, -0.3 + 0.3 / 21, -0.5])
    assert pts[1, 0] - pts[0, 0] == pytest.approx(1.0 / 21)
    assert pts[21, 1] - pts[0, 1] == pytest.approx(0.6 / 21)
    assert np.all(np.abs(pts[:, 0]) < 0.5) and np.all(np.abs(pts[:, 1]) < 0.3)
    assert pts[:, :2].mean(0) == pytest.approx([0, 0], abs=1e-12)


# ---------------------------------------------------------------------------------------------
# the committed example scenes (blend_scenes/make_lamps.py)

SCENES = __import__("pathlib").Path(__file__).absolute().parent.parent / "blend_scenes"


@pytest.mark.skipif(not (SCENES / "spiral_cfl.obj").exists(), reason="blend_scenes not generated")
def test_committed_scenes_match_the_generators():
    from solver.formats.meshio import read_mesh, read_points_csv
    for name, mesh in (("spiral_cfl.obj", spiral_cfl()), ("stick_3u.obj", stick_3u())):
        disk = read_mesh(SCENES / name)
        assert np.array_equal(disk.triangles, mesh.triangles), f"{name} is stale: run make_lamps.py"
        assert np.abs(disk.vertices - mesh.vertices).max() <= 5e-7 + 1e-12
        assert is_closed(disk) and orientation(disk) == "outward"
    ballast = read_mesh(SCENES / "ballast.obj")
    spiral_top = spiral_cfl().vertices[:, 2].max()
    assert ballast.vertices[:, 2].min() == pytest.approx(spiral_top, abs=1e-6)
    assert is_closed(ballast) and orientation(ballast) == "outward"
    table = read_mesh(SCENES / "desk.obj")
    assert table.uv is not None and np.allclose(table.vertices[:, 2], -0.5)
    assert area(table) == pytest.approx(0.6, rel=1e-9)
    pts, nrm = read_points_csv(SCENES / "desk_points.csv")
    ref_pts, _ = desk_grid_points()
    assert len(pts) >= 400 and np.allclose(pts, ref_pts, atol=5e-6) and np.allclose(nrm, [0, 0, 1])
