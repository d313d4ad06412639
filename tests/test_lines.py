"""Global lines (solver/formfactors/lines.py) and what the scene solve builds on them: the lamp side
of the balance from every patch (radiosity/lamp_side.py) and the exchange of a lamp with itself
(radiosity/lamp_rows.py).

References:
- directly opposed parallel squares: Modest #38 (references/closed_forms.parallel_rectangles);
- a closed convex box: no line from it meets it again (F_self = 0 exactly) and none reaches a face
  from behind (watertight fill rule);
- the bundled spiral, alone, reflectance 0 / 0.5 / 0.8: the photon tracer of bench/lamp_reflect.py
  (Embree, analog: every photon in one tally), `bench/lamp_reflect.py --trace --json
  bench/data/lamp_reflect.json` (8 M photons at rho 0, 1 M at 0.5 and 0.8): efficiency 0.59811 +-
  0.00017, 0.69238 +- 0.00046, 0.81595 +- 0.00039;
- the luminaire (blend_scenes/luminaire/luminaire.toml), same command (8 M photons): 281.15 +- 0.15
  lm out of 900, bare lamp 538.30 +- 0.16 lm, light output ratio 0.5223 +- 0.0003.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from references.closed_forms import parallel_rectangles
from solver.core.lamps import box, spiral_cfl
from solver.core.mesh import Mesh, triangle_geometry
from solver.core.scene import Scene, SceneObject, SolveSettings
from solver.formfactors.lines import hemisphere_directions, line_transfers
from solver.solves.radiosity import solve_scene

ROOT = Path(__file__).resolve().parents[1]
PHOTON = {0.0: (0.59811, 0.00017), 0.5: (0.69238, 0.00046), 0.8: (0.81595, 0.00039)}


def square(z, up: bool, k=4, a=1.0):
    """An a x a square at height z of 2 k^2 triangles, facing +z (up) or -z."""
    g = np.linspace(-a / 2, a / 2, k + 1)
    x, y = np.meshgrid(g, g)
    v = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, z)])
    i = np.arange(k * k).reshape(k, k) + np.arange(k)[:, None]
    q = np.stack([i, i + 1, i + k + 2, i + k + 1], -1).reshape(-1, 4)
    t = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    return Mesh(v, t if up else t[:, ::-1].copy())


def test_directions_cover_the_hemisphere_evenly():
    d = hemisphere_directions(512)
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0) and (d[:, 2] > 0).all()
    # equal-area lattice: the mean of z over the hemisphere is 1/2, of z^2 1/3 (to O(1/k))
    assert d[:, 2].mean() == pytest.approx(0.5, abs=1e-3) and (d[:, 2] ** 2).mean() == pytest.approx(1 / 3, abs=1e-3)


def test_parallel_squares_against_the_closed_form():
    """Plate 1 (facing up) to plate 2 (facing down) 0.5 above: F_12 of Modest #38. The lines'
    quadrature error: directions 2 pi / 128 sr apart and 64 pixels across the plate; every line
    from plate 1 ends on plate 2's front or escapes. Measured -0.0004 against 0.4155; asserted
    0.004 (1 %): the pixel grid's edge error on a 64-pixel-wide plate is about 1 / 64 of the edge
    band, the directions' about 1 / sqrt(128 x 64^2)."""
    p1, p2 = square(0.0, True), square(0.5, False)
    corners = np.concatenate([p1.corners, p2.corners])
    lt = line_transfers(corners, len(p1.triangles), 128, 64)
    a = triangle_geometry(p1.corners)[2]
    f = lt.fractions()
    to2 = (lt.dst >= len(p1.triangles)) & ~lt.back
    f12 = float(a @ np.bincount(lt.src[to2], weights=f[to2], minlength=len(a)) / a.sum())
    assert f12 == pytest.approx(float(parallel_rectangles(1.0, 1.0, 0.5)), abs=0.004)
    # nothing else is hit; each source's split sums to 1; its lines are what Cauchy's formula says
    assert not lt.back.any() and not ((lt.dst >= 0) & (lt.dst < len(p1.triangles))).any()
    assert np.bincount(lt.src, weights=f) == pytest.approx(1.0, abs=1e-12)
    assert float((lt.total / lt.expected).mean()) == pytest.approx(1.0, abs=0.01)


def test_closed_convex_box_never_meets_itself():
    b = box((0, 0, 0), (0.3, 0.2, 0.1), False)
    lt = line_transfers(b.corners, len(b.triangles), 64, 48)
    assert (lt.dst == -1).all() and not lt.back.any()
    assert float((lt.total / lt.expected).mean()) == pytest.approx(1.0, abs=0.02)


def test_touching_faces_pass_light_into_the_other_solid():
    """Two boxes touching face to face (a lamp's cap on a ballast): the source's touching face
    sends its light into the other box's solid, where it meets that box's top or sides from behind
    (the convention of the offset result points; lines.py), never the touching face's front."""
    a = box((0, 0, 0), (0.1, 0.1, 0.1), False)
    b = box((0, 0, 0.1), (0.1, 0.1, 0.2), False)
    corners = np.concatenate([a.corners, b.corners])
    lt = line_transfers(corners, len(a.triangles), 64, 32)
    cen, nrm, _ = triangle_geometry(corners)
    hit_b = lt.dst >= len(a.triangles)
    top_of_a = np.isclose(nrm[lt.src, 2], 1.0)
    assert hit_b.any() and (hit_b == top_of_a).all()  # only a's top reaches b, all of its lines do
    assert lt.back[hit_b].all() and (cen[lt.dst[hit_b], 2] > 0.1 + 1e-6).all()


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.8])
def test_reflecting_spiral_against_the_photon_tracer(rho):
    """The spiral alone, its own reflectance rho: efficiency within 0.002 of the photon tracer (the
    issue's target; measured -0.0001 / -0.0004 / -0.0015 at tolerance 1e-3, the rest of the
    difference the unshot residual, <= 1e-3 of the flux), the balance closed to rounding, and the
    lamp's patches taken from the lines, not from item buffers or the direct stage."""
    sc = Scene([SceneObject("Lamp", spiral_cfl(), "emitter", flux_lm=1000.0, reflectance=rho)])
    r = solve_scene(sc, SolveSettings(accuracy=0.005))
    ref, se = PHOTON[rho]
    assert abs(r.escaped_over_emitted - ref) < 0.002
    total = sum(r.absorbed_flux.values()) + r.escaped_flux + r.residual_flux + r.balance_error
    assert total == pytest.approx(1000.0, rel=1e-12) and abs(r.balance_error) < 1e-9 * 1000
    assert r.balance_standard_error == 0.0
    ls = r.decisions["emitters"]["Lamp"]["lamp_side"]
    assert ls["form_factors"].startswith("global lines") and ls["patches"] == 8224
    assert ls["self_fraction"] == pytest.approx(1 - PHOTON[0.0][0], abs=3 * PHOTON[0.0][1] + 3e-4)
    if rho > 0:
        assert "own_patches" in r.decisions["emitters"]["Lamp"]  # the direct stage left them out
        assert "reflecting_lamps" in r.decisions["exchange"]


def _two_lamps_room(rho_lamp=0.0):
    """Two spirals, translated copies, symmetric about x = 1.5 in a 3 x 2 x 2.5 m room."""
    lamp = spiral_cfl()
    room = box((0, 0, 0), (3, 2, 2.5), True, "Room")
    objs = []
    for k, x in enumerate((1.0, 2.0)):
        m = Mesh(lamp.vertices + np.array([x, 1.0, 2.0]), lamp.triangles, None, f"Lamp{k}")
        objs.append(SceneObject(f"Lamp{k}", m, "emitter", flux_lm=900.0, reflectance=rho_lamp))
    objs.append(SceneObject("Room", room, "receiver", reflectance=0.6, patch_size_m=0.5))
    return Scene(objs)


@pytest.mark.slow
def test_identical_lamps_absorb_identical_flux():
    """Two translated copies of one lamp, mirror images of each other in the room: each absorbs
    its own light by the same lines (its self fraction, to rounding) and the room's reflections
    alike; the mirror symmetry of the room is broken only by the room's own quadrature (patch
    centroids, hemicubes), so the two totals may differ by that: asserted 0.1 % (the issue's office
    had 340 against 367 lm, 8 %, from sampling 256 patches per lamp)."""
    r = solve_scene(_two_lamps_room(), SolveSettings(accuracy=0.02, tolerance=1e-3))
    s0 = r.decisions["emitters"]["Lamp0"]["lamp_side"]["self_fraction"]
    s1 = r.decisions["emitters"]["Lamp1"]["lamp_side"]["self_fraction"]
    assert s0 == pytest.approx(s1, rel=1e-9)
    a0, a1 = r.absorbed_flux["Lamp0"], r.absorbed_flux["Lamp1"]
    assert a0 == pytest.approx(a1, rel=1e-3)
    assert abs(r.balance_error) < 1e-9 * 1800.0


@pytest.mark.slow
def test_luminaire_light_output_ratio_against_the_photon_tracer():
    """The bundled luminaire: flux out and LOR within 0.5 % of the photon tracer (the issue's target;
    measured 280.81 lm, -0.12 %, and 0.5218, -0.10 %), the balance closed."""
    from solver.formats.scenefile import read_scene_file

    class Quiet:
        quiet = True

        def info(self, *a):
            pass

        def warn(self, *a):
            pass
    scene, settings, _ = read_scene_file(ROOT / "blend_scenes" / "luminaire" / "luminaire.toml", Quiet())
    settings.accuracy = 0.005
    r = solve_scene(scene, settings, workers=2)
    assert r.escaped_flux == pytest.approx(281.15, rel=0.005)
    assert r.light_output_ratio == pytest.approx(0.5223, rel=0.005)
    assert abs(r.balance_error) < 1e-3 * 900.0


def _black_room_spiral():
    """The spiral 2.0 m high, off centre, in a black 4 x 4 x 2.8 m room (floor, ceiling, walls
    apart): absorbed flux per object = the first bounce's direct flux on it."""
    lamp = spiral_cfl()
    m = Mesh(lamp.vertices + np.array([1.3, 2.2, 2.0]), lamp.triangles, None, "Lamp")
    room = box((0, 0, 0), (4, 4, 2.8), True)
    z = room.corners[:, :, 2]
    parts = {"Floor": (z < 1e-9).all(1), "Ceiling": (z > 2.8 - 1e-9).all(1)}
    parts["Walls"] = ~(parts["Floor"] | parts["Ceiling"])
    objs = [SceneObject("Lamp", m, "emitter", flux_lm=1000.0)]
    objs += [SceneObject(k, Mesh(room.vertices, room.triangles[sel], None, k), "receiver", patch_size_m=0.5)
             for k, sel in parts.items()]
    return Scene(objs)


@pytest.mark.slow
def test_the_first_bounce_keeps_the_direct_stages_split_among_objects():
    """Away from the lamp's near field the first bounce is scaled to the lamp side's flux by one
    factor per lamp, not per object: the lines' split among the objects is quantised by their
    directions (the issue's room: floor +6.6 %, walls -1.3 % at 128 directions), the direct stage's
    is within its accuracy. Reference:
    the same room's direct stage converged (focused views 128, the same patches; its flux per object
    is the centroid rule's, a different method from the accuracy's pick), each object's share of
    the flux on the room; asserted 0.2 % per object: measured +0.018 / +0.017 / -0.014 % (floor,
    ceiling, walls; the accuracy 0.01 run's per-point errors average out over whole objects), while
    scaling each object by the lines' split (NEAR_FIELD = 0) gives +0.26 / -0.40 / +0.17 % here
    (and up to 6.6 % in the issue's room). The common factor is the lines' total over the direct
    stage's: within 1 % of 1 (measured 0.9975)."""
    sc = _black_room_spiral()
    r = solve_scene(sc, SolveSettings(accuracy=0.01))
    ref = solve_scene(sc, SolveSettings(method="focused", resolution=128))
    names = ("Floor", "Ceiling", "Walls")
    got = np.array([r.absorbed_flux[k] for k in names])
    want = np.array([float((s.e_direct * s.areas).sum()) for s in ref.receivers])
    assert [s.name for s in ref.receivers] == list(names)
    np.testing.assert_allclose(got / got.sum(), want / want.sum(), rtol=0.002)
    f = r.decisions["balance"]["direct_flux_scaled"]["factors"]["Lamp"]
    assert len(set(f.values())) == 1 and abs(f["Floor"] - 1.0) < 0.01
    assert abs(r.balance_error) < 1e-9 * 1000.0
