"""Scene radiosity (solver/solves/radiosity/) against exact enclosures, conservation laws and an
independent Monte Carlo path tracer (references/path_tracer.py).

References and tolerances (Cohen & Wallace 1993, Radiosity and Realistic Image Synthesis):
- closed enclosure of uniform rho, total flux Phi: area means E = Phi / (S (1 - rho)) and
  E_ind = rho Phi / (S (1 - rho)) (CIE 171:2006 5.8). The solve stops with
  an unshot residual U; all of it would still be absorbed by the walls, so the area mean may be low
  by at most U / ((1 - rho) S) (a geometric series of the unshot flux), plus |balance_error| /
  ((1 - rho) S). The tests assert exactly that bracket. The first bounce is scaled to the lamp
  side's flux (radiosity/membership.first_bounce), so balance_error is rounding, and the scale
  is the inverse of the direct stage's centroid rule: that of a point source's closed form.
- integrating sphere: E_ind = rho Phi / (A (1 - rho)) at every point (F(dA -> A_j) = A_j / A on a
  sphere); the faceted icosphere's patches are not on the sphere, which costs up to 1.2 % per point
  (measured at 1280 facets: the spread of sum_j F_ij A/A_j); asserted at 2 %.
- black room: every emitted lumen is absorbed (CIE 171:2006 5.4): absorbed = Phi to rounding, and
  the points' sum E A = Phi to the centroid rule's error of the point-source closed form on the
  same patches (computed here independently).
- sphere with a port, emitting inner wall of reflectance rho: escape = p / (1 - rho (1 - p)) exactly,
  p the port's share of the form factor (the same from every element of a sphere).
"""
from __future__ import annotations

import numpy as np
import pytest

from solver import compute_irradiance
from solver.core.errors import Cancelled, SolverError
from solver.core.geometry import sphere_factors
from solver.core.lamps import box
from solver.core.mesh import Mesh, is_closed, make_patches
from solver.core.pool import SERIAL_BLOCK
from solver.core.scene import Grid, Scene, SceneObject, SolveSettings
from solver.formfactors.analytic import point_triangle_form_factors
from solver.formfactors.itembuffer import item_buffer, targets_context
from solver.solves.radiosity import solve_scene, standin
from solver.solves.radiosity.exchange import RowsJob, rows_job
from solver.solves.radiosity.patches import exchange_patches
from solver.solves.radiosity.standin import row_targets, stand_in

from references.path_tracer import Scene as MCScene




def icosphere(radius, subdiv, inward=False, name="sphere"):
    g = (1 + 5 ** 0.5) / 2
    v = [[-1, g, 0], [1, g, 0], [-1, -g, 0], [1, -g, 0], [0, -1, g], [0, 1, g], [0, -1, -g], [0, 1, -g],
         [g, 0, -1], [g, 0, 1], [-g, 0, -1], [-g, 0, 1]]
    f = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
         [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
         [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    v = [np.array(p, float) / np.linalg.norm(p) for p in v]
    for _ in range(subdiv):
        cache, nf = {}, []

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = v[a] + v[b]
                v.append(m / np.linalg.norm(m))
                cache[key] = len(v) - 1
            return cache[key]
        for a, b, c in f:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            nf += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        f = nf
    t = np.array(f)
    return Mesh(np.array(v) * radius, np.ascontiguousarray(t[:, ::-1] if inward else t), None, name)


def lamp_box(centre, half, name="Lamp"):
    c = np.asarray(centre, float)
    return box(c - half, c + half, False, name)


def globe(centre, radius, name="Lamp", subdiv=3):
    """A nearly isotropic convex lamp: an icosphere of 1280 facets (subdiv 3)."""
    m = icosphere(radius, subdiv, name=name)
    return Mesh(m.vertices + np.asarray(centre, float), m.triangles, None, name)


def cube_scene(rho, flux=1e4, patch=1.0, lamp_half=0.01):
    room = box((0, 0, 0), (4, 4, 4), True, "Room")
    return Scene([SceneObject("Lamp", globe((2, 2, 2), lamp_half), "emitter", flux_lm=flux),
                  SceneObject("Room", room, "receiver", reflectance=rho, patch_size_m=patch)])


def centroid_rule(patch, phi=1e4):
    """Independent: the centroid rule applied to an isotropic point source's closed form
    E = I h / d^3 (I = Phi / 4 pi) on the cube's patches: the discretisation error the direct stage
    must show for a tiny globe lamp (1 cm radius 2 m away: (r/d)^2 = 2.5e-5 from a point source).
    The globe's facets make its intensity deviate by at most globe_anisotropy() from isotropic, so
    the two sums may differ by that fraction of Phi (both integrate exactly to Phi)."""
    p = make_patches(box((0, 0, 0), (4, 4, 4), True), patch)
    d = p.centroids - 2.0
    dist = np.linalg.norm(d, axis=1)
    e_pt = phi / (4 * np.pi) * np.abs((d * p.normals).sum(1)) / dist ** 3
    return float((e_pt * p.areas).sum())


def globe_anisotropy():
    """max |I(d) / mean I - 1| over 20,000 directions of the faceted globe: I = sum max(n.d, 0) A."""
    c = globe((0, 0, 0), 1.0).corners
    cr = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    d = np.random.default_rng(0).normal(size=(20000, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    i = (np.maximum(d @ cr.T, 0)).sum(1)
    return float(np.abs(i / i.mean() - 1).max())


def balance_sum(r):
    return sum(r.absorbed_flux.values()) + r.escaped_flux + r.residual_flux + r.balance_error


# ---------------------------------------------------------------------------------------------
# enclosures with exact answers


@pytest.mark.slow
@pytest.mark.parametrize("rho", [0.5, 0.8])
def test_closed_cube_area_mean_matches_closed_form(rho):
    r = solve_scene(cube_scene(rho), SolveSettings(lamp_samples=0))
    rec = r.receivers[0]
    s = rec.areas.sum()
    assert s == pytest.approx(96.0)
    assert r.decisions["exchange"]["form_factors"].startswith("analytic")  # nothing blocks
    assert "left out" in r.decisions["emitters"]["Lamp"]["exchange"]
    exact = 1e4 / (s * (1 - rho))
    # the flux the walls absorbed is (1 - rho) x their area-mean irradiance (the shooting's fluxes)
    mean = r.absorbed_flux["Room"] / ((1 - rho) * s)
    low = (r.residual_flux / (1 - rho) + abs(r.balance_error) + r.escaped_flux) / ((1 - rho) * s)
    high = abs(r.balance_error) / ((1 - rho) * s)
    assert exact - low - 1e-9 * exact <= mean <= exact + high + 1e-9 * exact
    assert r.residual_flux < 1e-3 * 1e4  # the stopping rule
    # per patch, E_indirect is a final gather at the centroid: its area mean differs from the flux
    # by the centre-point factors' non-reciprocity (Baum, Rushmeier & Winget 1989: +7 % at a distance of 2
    # patch sizes, less beyond; most of a cube wall's flux comes from farther): measured 0.6 % at
    # 1 m patches, asserted 1.5 %
    exact_ind = rho * 1e4 / (s * (1 - rho))
    mean_ind = float((rec.e_indirect * rec.areas).sum() / s)
    assert mean_ind == pytest.approx(exact_ind, rel=0.015)
    # the first bounce is scaled from the direct stage's centroid rule (that of a point source's
    # closed form, to the globe's anisotropy) to the lamp side's exact flux: the balance closes
    scale = r.decisions["balance"]["direct_flux_scaled"]["factors"]["Lamp"]["Room"]
    assert scale == pytest.approx(1e4 / centroid_rule(1.0), abs=globe_anisotropy() + 1e-4)
    assert abs(r.balance_error) < 1e-9 * 1e4
    assert balance_sum(r) == pytest.approx(1e4, rel=1e-12)


@pytest.mark.slow
def test_tight_tolerance_closes_the_gap():
    r = solve_scene(cube_scene(0.8), SolveSettings(tolerance=1e-7, lamp_samples=0, max_iterations=500))
    mean = r.absorbed_flux["Room"] / (0.2 * 96.0)
    exact = 1e4 / (96.0 * 0.2)
    # the room absorbs what neither the lamp (which joins the exchange at this tolerance: its 1 cm
    # sphere intercepts 2.5e-5 of the reflections) took nor the rows let through (hemicube pixels
    # along the cube's edges that miss every patch: measured 3.5 lm of the 40,000 shot), to the
    # residual and rounding: the first bounce is scaled to the lamp side's flux, so nothing else is left
    lost = r.absorbed_flux["Lamp"] + r.escaped_flux + r.residual_flux + abs(r.balance_error)
    assert mean == pytest.approx(exact - lost / (0.2 * 96.0), abs=1e-9 * exact)
    assert r.absorbed_flux["Lamp"] < 1e-4 * 1e4 and r.escaped_flux < 5e-4 * 1e4
    assert r.residual_flux < 1e-7 * 1e4 and r.converged


@pytest.mark.slow
def test_iteration_cap_and_tolerance_are_respected():
    r = solve_scene(cube_scene(0.8), SolveSettings(max_iterations=3, lamp_samples=0))
    assert r.iterations == 3 and not r.converged
    assert r.residual_flux == pytest.approx(1e4 * 0.8 ** 4, rel=0.02)  # closed room: U_k = rho^(k+1) Phi
    for tol in (1e-2, 1e-4):
        r = solve_scene(cube_scene(0.5), SolveSettings(tolerance=tol, lamp_samples=0))
        assert r.converged and r.residual_flux < tol * 1e4
        # and it did not run longer than needed: one iteration less would not have met it
        assert r.residual_flux / 0.5 >= tol * 1e4 * 0.999


@pytest.mark.slow
def test_black_room_absorbs_everything():
    """CIE 171:2006 5.4: all flux is absorbed; Phi / 6 per face of the cube."""
    r = solve_scene(cube_scene(0.0, patch=0.25), SolveSettings(lamp_samples=0))
    assert r.iterations == 0 and r.escaped_flux == pytest.approx(0.0, abs=1e-9)
    rec = r.receivers[0]
    got = float((rec.e * rec.areas).sum())
    rule = centroid_rule(0.25)
    p = make_patches(box((0, 0, 0), (4, 4, 4), True), 0.25)
    assert got == pytest.approx(rule, abs=(globe_anisotropy() + 1e-4) * 1e4)
    assert r.absorbed_flux["Room"] == pytest.approx(1e4, rel=1e-12)
    assert abs(r.balance_error) < 1e-9 * 1e4
    for face in range(6):
        sel = np.abs(p.normals[:, face // 2] ) > 0.5
        sel &= (p.centroids[:, face // 2] < 2) == (face % 2 == 0)
        assert float((rec.e[sel] * rec.areas[sel]).sum()) == pytest.approx(1e4 / 6, rel=2e-3)


@pytest.mark.slow
def test_integrating_sphere_per_point():
    rho, phi, radius = 0.8, 1000.0, 0.5
    shell = icosphere(radius, 3, inward=True, name="Sphere")
    sc = Scene([SceneObject("Lamp", globe((0, 0, 0), 0.005, subdiv=1), "emitter", flux_lm=phi),
                SceneObject("Sphere", shell, "receiver", reflectance=rho)],
               [Grid("Inside", np.array([[0.2, 0.0, 0.0], [0.0, -0.3, 0.1]]),
                     np.array([[1.0, 0, 0], [0, 0, -1.0]]))])
    r = solve_scene(sc, SolveSettings(tolerance=1e-6, lamp_samples=0, max_iterations=200))
    rec = r.receivers[0]
    area = rec.areas.sum()
    e_ind = rho * (phi - abs(r.balance_error)) / (area * (1 - rho))
    assert np.abs(rec.e_indirect / e_ind - 1).max() < 0.02
    # a point inside sees the wall's uniform radiosity B = E_ind / rho x rho ... = rho E_total
    b = rho * (rec.e * rec.areas).sum() / area
    assert np.abs(r.grids[0].e_indirect / b - 1).max() < 0.02


@pytest.mark.slow
def test_sphere_with_port_emitter_re_emits():
    """Emitting inner wall of reflectance rho, port fraction p: escape p / (1 - rho (1 - p))."""
    shell = icosphere(0.5, 2, inward=True)
    cen = shell.corners.mean(1)
    keep = cen[:, 2] < 0.5 * np.cos(np.radians(35))
    lamp = Mesh(shell.vertices, shell.triangles[keep], None, "Shell")
    area_all = 0.5 * np.linalg.norm(np.cross(shell.corners[:, 1] - shell.corners[:, 0],
                                             shell.corners[:, 2] - shell.corners[:, 0]), axis=1)
    p = float(area_all[~keep].sum() / area_all.sum())
    for rho in (0.0, 0.6):
        sc = Scene([SceneObject("Shell", lamp, "emitter", flux_w=100.0, reflectance=rho)])
        r = solve_scene(sc, SolveSettings(tolerance=1e-6, lamp_samples=0, method="hemicube",
                                          resolution=64, max_iterations=200))
        exact = p / (1 - rho * (1 - p))
        # the faceted shell's elements see the port under slightly different factors (the A_j / A
        # rule holds on the true sphere): measured +0.8 % (rho = 0) and +0.7 % (rho = 0.6), asserted 3 %
        assert r.escaped_over_emitted == pytest.approx(exact, rel=0.03)
        assert balance_sum(r) == pytest.approx(100.0, rel=1e-12)
        if rho == 0.0:
            esc0 = r.escaped_over_emitted
    # the re-emission raises the escape by the closed form's ratio (the facet error cancels)
    ratio = (p / (1 - 0.6 * (1 - p))) / p
    assert r.escaped_over_emitted / esc0 == pytest.approx(ratio, rel=0.01)


# ---------------------------------------------------------------------------------------------
# a small office-like room: lamps, a table, reflectances


def room_scene(rho=(0.7, 0.5, 0.2), table_rho=0.3, lamps=((1.0, 1.5),), patch=0.5, table=True,
               flux=1000.0):
    """A 3 x 3 x 2.5 m room (floor, ceiling, walls as separate receivers), flat 0.4 x 0.4 m panel
    lamps 2.2 m high emitting downward, a 1 x 1 m table (a 5 cm slab at 0.7 m), a grid at 0.85 m."""
    objs = []
    for k, (x, y) in enumerate(lamps):
        v = np.array([[x - .2, y - .2, 2.2], [x + .2, y - .2, 2.2], [x + .2, y + .2, 2.2], [x - .2, y + .2, 2.2]])
        objs.append(SceneObject(f"Lamp{k}", Mesh(v, np.array([[0, 2, 1], [0, 3, 2]]), None, f"Lamp{k}"),
                                "emitter", flux_lm=flux))
    room = box((0, 0, 0), (3, 3, 2.5), True)
    c = room.corners
    z = c[:, :, 2]
    parts = {"Floor": (z < 1e-9).all(1), "Ceiling": (z > 2.5 - 1e-9).all(1)}
    parts["Walls"] = ~(parts["Floor"] | parts["Ceiling"])
    for (name, sel), r_ in zip(parts.items(), (rho[2], rho[0], rho[1])):
        objs.append(SceneObject(name, Mesh(room.vertices, room.triangles[sel], None, name), "receiver",
                                reflectance=r_, patch_size_m=patch))
    if table:
        objs.append(SceneObject("Table", box((1.0, 1.0, 0.65), (2.0, 2.0, 0.7), name="Table"), "occluder",
                                reflectance=table_rho, patch_size_m=patch))
    xs = np.array([0.4, 1.5, 2.6])
    gp = np.array([[x, y, 0.85] for y in xs for x in xs])
    return Scene(objs, [Grid("Work", gp, np.tile([0.0, 0, 1], (len(gp), 1)))])


def mc_reference(scene, paths, seed=3):
    """The same scene for the path tracer: triangles, reflectance and exitance per triangle."""
    corners, rho, m = [], [], []
    for o in scene.objects:
        c = o.mesh.corners
        corners.append(c)
        rho.append(np.full(len(c), o.reflectance))
        area = 0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1).sum()
        m.append(np.full(len(c), (o.flux_lm or 0.0) / area))
    mc = MCScene(np.concatenate(corners), np.concatenate(rho), np.concatenate(m))
    g = scene.grids[0]
    return mc.irradiance(g.points, g.normals, paths=paths, seed=seed)


def test_every_rho_zero_gives_the_direct_numbers_exactly():
    sc = room_scene(rho=(0, 0, 0), table_rho=0.0, patch=0.8)
    r = solve_scene(sc, SolveSettings(method="hemicube", resolution=64, lamp_samples=32))
    assert "skipped" in r.decisions["indirect"] and r.iterations == 0
    lamp = sc.objects[0]
    occ = [o.mesh for o in sc.objects if o.name in r.decisions["emitters"]["Lamp0"]["occluders"]]
    assert [o for o in r.decisions["emitters"]["Lamp0"]["occluders"]] == ["Table"]  # walls cannot block
    d = r.decisions["offset_m"]
    for rec in r.receivers + r.grids:
        ref = compute_irradiance(lamp.mesh, rec.points + d * rec.normals, rec.normals, flux_lm=1000.0,
                                 occluders=occ, method="hemicube", resolution=64)
        np.testing.assert_array_equal(rec.e_direct, ref.irradiance)
        np.testing.assert_array_equal(rec.e, ref.irradiance)
        assert not rec.e_indirect.any()
    # indirect = false ignores the reflectances: the same numbers
    r2 = solve_scene(room_scene(patch=0.8), SolveSettings(method="hemicube", resolution=64, lamp_samples=32,
                                                          indirect=False))
    for a, b in zip(r.receivers + r.grids, r2.receivers + r2.grids):
        np.testing.assert_array_equal(a.e, b.e)


@pytest.mark.slow
def test_two_lamps_give_the_sum_of_each_alone():
    st = SolveSettings(method="hemicube", resolution=64, lamp_samples=16)
    both = solve_scene(room_scene(lamps=((0.8, 1.5), (2.2, 1.5)), patch=1.0), st)
    singles = []
    for k in (0, 1):
        sc = room_scene(lamps=((0.8, 1.5), (2.2, 1.5)), patch=1.0)
        other = sc.objects[1 - k]
        other.role, other.flux_lm = "occluder", None  # the other lamp still blocks and absorbs
        singles.append(solve_scene(sc, SolveSettings(method="hemicube", resolution=64, lamp_samples=16)))
    for i, s in enumerate(both.receivers + both.grids):
        a = singles[0].receivers + singles[0].grids
        b = singles[1].receivers + singles[1].grids
        # direct: exactly the sum (each emitter's stage sees the same occluders)
        np.testing.assert_allclose(s.e_direct, a[i].e_direct + b[i].e_direct, rtol=1e-12, atol=1e-12)
        # indirect: linear in the sources too, to the stopping tolerance (0.1 % of the flux)
        np.testing.assert_allclose(s.e_indirect, a[i].e_indirect + b[i].e_indirect,
                                   rtol=0.0, atol=5e-3 * s.e_indirect.max())
    assert both.emitted_flux == pytest.approx(2000.0)


@pytest.mark.slow
def test_table_shadows_the_floor_and_reflections_fill_it():
    r = solve_scene(room_scene(), SolveSettings(method="hemicube", resolution=64, lamp_samples=32))
    floor = r.receivers[0]
    assert floor.name == "Floor"
    under = ((floor.points[:, :2] > 1.1) & (floor.points[:, :2] < 1.9)).all(1)
    assert under.sum() >= 2
    # the lamp (1.0, 1.5) is above the table's edge: the floor under the table's middle gets no direct
    mid = under & (floor.points[:, 0] > 1.45)
    assert mid.any() and floor.e_direct[mid].max() < 1e-9
    # outside the table's shadow (the lamp's centre projects the table 1.44x larger) all is lit
    x, y = floor.points[:, 0], floor.points[:, 1]
    lit = (x < 0.9) | (x > 2.5) | (y < 0.7) | (y > 2.3)
    assert floor.e_direct[lit].min() > 5.0
    # and the indirect light reaches it (walls and the table's underside do not; the floor does)
    assert floor.e_indirect[mid].min() > 1.0
    # without the table the same points are lit directly
    r0 = solve_scene(room_scene(table=False), SolveSettings(method="hemicube", resolution=64, lamp_samples=32))
    assert r0.receivers[0].e_direct[mid].min() > 15.0
    # the balance adds up to its stated terms
    assert balance_sum(r) == pytest.approx(1000.0, rel=1e-12)
    assert abs(r.balance_error) < 0.02 * 1000.0


@pytest.mark.slow
def test_reciprocity_of_item_buffer_rows():
    """A_i F_ij = A_j F_ji for the hemicube item buffer's patch factors in an empty room (partial
    occlusion makes centre-point factors non-reciprocal by any amount), over pairs at least 5 patch
    sizes apart (the exact centre-point factors are then reciprocal to 0.6 %, flux-weighted;
    Baum, Rushmeier & Winget 1989), on 100 patches. The asymmetry comes from pixel aliasing: each factor is
    off by the hemicube error e (measured here against the exact analytic factors), so the
    flux-weighted asymmetry is at most 2 e + 1 %; aliasing scales with the pixel size, so
    quadrupling N must cut it by more than 2.5x (measured 4.2x on the whole room: 19.7 % at N = 64,
    4.7 % at 256; a 0.3 m patch 3 m away spans 3 pixels at 64, 13 at 256; Cohen & Greenberg 1985)."""
    sc = room_scene(rho=(0.5, 0.5, 0.5), patch=0.5, table=False)
    parts = [make_patches(o.mesh, o.patch_size_m) for o in sc.objects if o.role != "emitter"]
    corners = np.concatenate([p.corners for p in parts])
    cen = np.concatenate([p.centroids for p in parts])
    nrm = np.concatenate([p.normals for p in parts])
    area = np.concatenate([p.areas for p in parts])
    sub = np.sort(np.random.default_rng(5).choice(len(area), 100, replace=False))
    ctx = targets_context(corners)
    pts = cen[sub] + 1e-6 * nrm[sub]
    a = area[sub]
    far = np.linalg.norm(cen[sub][:, None] - cen[sub][None], axis=2) >= 5 * np.sqrt(area.max())
    exact = point_triangle_form_factors(pts - ctx.offset, nrm[sub], ctx.emit_corners, ctx.emit_normals)
    ae = a[:, None] * exact[:, sub]
    assert np.abs(ae - ae.T)[far].sum() / ae[far].sum() < 0.01
    asym = {}
    for n in (64, 256):
        f, back = item_buffer(pts, nrm[sub], ctx, np.ones(len(area), dtype=bool), n)
        assert np.all(f.sum(1) + back.sum(1) <= 1 + 1e-9) and f.sum(1).min() > 0.999  # closed room
        af = a[:, None] * f[:, sub]
        asym[n] = np.abs(af - af.T)[far].sum() / af[far].sum()
        err = np.abs(f[:, sub] - exact[:, sub])[far].sum() / exact[:, sub][far].sum()
        assert asym[n] <= 2 * err + 0.01
    assert asym[256] < asym[64] / 2.5 and asym[256] < 0.08


@pytest.mark.slow
def test_against_an_independent_path_tracer():
    """Grid at 0.85 m in the room with a table: hemilux (hybrid direct: exact analytic factors times
    z-buffer visibility; exchange hemicube 64, 0.35 m patches) against references/path_tracer.py (no
    shared code). Tolerance per point: 3 standard errors of the Monte Carlo mean plus 3 % of E
    (the indirect part's discretisation: within 3 % of its value at half the patch size in
    test_convergence; the indirect is a quarter of E here, so 3 % of E leaves room for 12 % of it
    at one point). (The hemicube 128 direct is 5 % low at the two points 0.5 m beside the lamp's
    axis, where the panel is seen across the hemicube's face edges; hybrid agrees with the tracer's
    direct part to 0.3 %.)"""
    sc = room_scene(patch=0.35)
    r = solve_scene(sc, SolveSettings(method="hybrid", lamp_samples=32, tolerance=1e-4))
    e, se, ed, ei = mc_reference(sc, paths=3000)
    g = r.grids[0]
    tol = 3 * se + 0.03 * e
    assert np.all(np.abs(g.e - e) <= tol), (g.e, e, se)
    # the indirect part alone, which is the radiosity solve's own: 3 SE + 5 %
    assert np.abs(g.e_indirect - ei).mean() <= 0.05 * ei.mean() + 3 * se.mean()


@pytest.mark.slow
def test_convergence_in_patch_size_and_resolution():
    """The indirect grid illuminance converges: differences shrink as the patches halve and the
    exchange hemicube doubles."""
    vals = {}
    for patch in (1.2, 0.6, 0.4):
        r = solve_scene(room_scene(patch=patch), SolveSettings(method="hemicube", resolution=64,
                                                               lamp_samples=16, tolerance=1e-4))
        vals[patch] = r.grids[0].e_indirect
    d1 = np.abs(vals[1.2] - vals[0.4]).mean()
    d2 = np.abs(vals[0.6] - vals[0.4]).mean()
    assert d2 < d1 and d2 < 0.03 * vals[0.4].mean()
    res = {}
    for n in (16, 32, 128):
        r = solve_scene(room_scene(patch=1.0), SolveSettings(method="hemicube", resolution=64, lamp_samples=16,
                                                             tolerance=1e-4, exchange_resolution=n))
        res[n] = r.grids[0].e_indirect
    assert np.abs(res[32] - res[128]).mean() < np.abs(res[16] - res[128]).mean()
    assert np.abs(res[32] - res[128]).mean() < 0.03 * res[128].mean()


@pytest.mark.slow
def test_memory_budget_streams_rows_with_the_same_answer():
    sc = room_scene(patch=1.2)
    a = solve_scene(sc, SolveSettings(method="hemicube", resolution=64, lamp_samples=16))
    b = solve_scene(room_scene(patch=1.2), SolveSettings(method="hemicube", resolution=64, lamp_samples=16,
                                                         memory_budget_bytes=0))
    assert b.decisions["exchange"]["rows_stored"] == 0 and a.decisions["exchange"]["rows_recomputed_per_iteration"] == 0
    for x, y in zip(a.receivers + a.grids, b.receivers + b.grids):
        # the same rows, but stored (float32) or recomputed (float64) in the final gather
        np.testing.assert_allclose(x.e, y.e, rtol=1e-6)
    assert a.iterations == b.iterations


@pytest.mark.slow
def test_workers_give_the_same_numbers():
    sc = room_scene(patch=1.2)
    a = solve_scene(sc, SolveSettings(method="hemicube", resolution=64, lamp_samples=16), workers=1)
    b = solve_scene(room_scene(patch=1.2), SolveSettings(method="hemicube", resolution=64, lamp_samples=16),
                    workers=2)
    for x, y in zip(a.receivers + a.grids, b.receivers + b.grids):
        np.testing.assert_allclose(x.e, y.e, rtol=1e-12, atol=1e-12)


@pytest.mark.slow
def test_cancel_and_bad_input():
    calls = []

    def progress(stage, done, total):
        calls.append(stage)
        return not stage.startswith("iteration")

    with pytest.raises(Cancelled):
        solve_scene(room_scene(patch=1.2), SolveSettings(method="hemicube", resolution=32, lamp_samples=8),
                    progress=progress)
    assert "direct" in calls and "form factors" in calls
    sc = room_scene()
    sc.objects[1].reflectance = 1.0
    with pytest.raises(SolverError, match="reflectance"):
        solve_scene(sc)
    with pytest.raises(SolverError, match="tolerance"):
        solve_scene(room_scene(), SolveSettings(tolerance=0))


def test_light_on_a_back_side_is_absorbed_there():
    """A one-sided shade (front facing the floor) under a downward panel: the lamp's light strikes
    its back side, which neither reflects nor reports it but absorbs it; the balance must still
    close (to the centroid error) and the shade must not reflect that light."""
    v = np.array([[0.5, 0.5, 2.2], [1.5, 0.5, 2.2], [1.5, 1.5, 2.2], [0.5, 1.5, 2.2]])
    lamp = Mesh(v, np.array([[0, 2, 1], [0, 3, 2]]), None, "Lamp")
    s = np.array([[0.0, 0.0, 1.8], [2.0, 0.0, 1.8], [2.0, 2.0, 1.8], [0.0, 2.0, 1.8]])
    shade = Mesh(s, np.array([[0, 2, 1], [0, 3, 2]]), None, "Shade")  # normal -z: back faces the lamp
    f = np.array([[-3.0, -3, 0], [5, -3, 0], [5, 5, 0], [-3, 5, 0]])
    floor = Mesh(f, np.array([[0, 1, 2], [0, 2, 3]]), None, "Floor")
    sc = Scene([SceneObject("Lamp", lamp, "emitter", flux_w=100.0),
                SceneObject("Shade", shade, "occluder", reflectance=0.5, patch_size_m=0.5),
                SceneObject("Floor", floor, "receiver", patch_size_m=1.0)])
    r = solve_scene(sc, SolveSettings(method="hemicube", resolution=64, lamp_samples=0))
    # the 2 x 2 m shade 0.4 m below a 1 x 1 m panel catches most of its light, on its back
    assert r.absorbed_flux["Shade"] > 50.0
    assert r.decisions["balance"]["reflected_first_bounce"] == pytest.approx(0.0, abs=1e-9)
    assert abs(r.balance_error) < 0.01 * 100.0
    assert balance_sum(r) == pytest.approx(100.0, rel=1e-12)


# ---------------------------------------------------------------------------------------------
# issue 9 follow-up: the lamp's fine mesh only where its detail matters; the direct stage's accuracy


def lamp_in_room(patch=1.0):
    """A coarse spiral (8 around, 16 per turn: 1,520 triangles) under a reflecting ballast (rho 0.5,
    touching it, so the lamp joins the exchange as an absorber and blocker) in a 3 x 3 x 2.5 m room."""
    from solver.core.lamps import ballast_housing, spiral_cfl
    lamp = spiral_cfl(segments_around=8, segments_per_turn=16).transformed(offset=(1.5, 1.5, 2.0))
    top = lamp.vertices[:, 2].max()
    ballast = ballast_housing(top - 1.5, segments=16).transformed(offset=(1.5, 1.5, 1.5))
    sc = room_scene(lamps=(), patch=patch, table=True)
    sc.objects[:0] = [SceneObject("Lamp", lamp, "emitter", flux_lm=900.0),
                      SceneObject("Ballast", ballast, "occluder", reflectance=0.5)]
    return sc


@pytest.mark.slow
def test_stand_in_keeps_the_answers_of_the_fine_mesh(monkeypatch):
    """The lamp only absorbs and blocks in the exchange; far rows see a stand-in of at most 300
    triangles. Derived tolerance: in a row that uses it, no factor to the lamp nor any factor the
    lamp hides changes by more than f = ((r + deviation) / d)^2 (both lie in that sphere), so the
    first redistribution moves at most 2 B, B = sum over those rows of shot flux x f (decisions
    bound_flux), and further bounces at most 2 B / (1 - rho_max) in all: the sum over objects of
    |absorbed change| stays within that (plus the two runs' residuals). The grid's indirect light
    moves by the same fraction of the light reflected in all (2 B / ((1 - rho_max) x first bounce)),
    taken as its relative tolerance."""
    st = SolveSettings(method="hemicube", resolution=32, lamp_samples=16, exchange_resolution=32,
                       lamp_stand_in=True)
    assert "stand_ins" not in solve_scene(lamp_in_room(), SolveSettings(  # opt-in: off by default
        method="hemicube", resolution=32, lamp_samples=16, exchange_resolution=32)).decisions["exchange"]
    monkeypatch.setattr(standin, "STANDIN_MAX_TRIANGLES", 10 ** 9)
    fine = solve_scene(lamp_in_room(), st)
    assert "stand_ins" not in fine.decisions["exchange"]
    monkeypatch.setattr(standin, "STANDIN_MAX_TRIANGLES", 300)
    coarse = solve_scene(lamp_in_room(), st)
    si = coarse.decisions["exchange"]["stand_ins"]["Lamp"]
    assert si["triangles"] <= 300 and si["fine_triangles"] == 1520
    assert si["rows_with_stand_in"] > 0 and si["rows_with_fine_mesh"] > 0  # the ballast's rows stay fine
    # the stand-in's hits are the lamp's: per object, the rows' sums through their exchange columns
    # equal the item buffer's sums through its own triangles' objects (floor rows, far from the lamp)
    objs = lamp_in_room().objects
    pat = exchange_patches(objs, [True] * len(objs))
    closed = np.array([is_closed(o.mesh) for o in objs])
    tgt = row_targets(pat, closed, [0], {0: stand_in(objs[0].mesh, 300)})
    fl = np.nonzero(pat.obj == 2)[0]
    p, n = pat.centroids[fl] + 1e-6 * pat.normals[fl], pat.normals[fl]
    rows = rows_job(RowsJob(p, n, tgt.targets, tgt.cull, tgt.obj, len(objs), 64, False, tgt.columns))
    data, cols, lengths = rows.data, rows.cols, rows.lengths
    via_cols = np.zeros((len(fl), len(objs)))
    np.add.at(via_cols, (np.repeat(np.arange(len(fl)), lengths), pat.obj[cols]), data)
    f, _ = item_buffer(p, n, tgt.targets, tgt.cull, 64)
    via_ctx = np.stack([f[:, tgt.obj == k].sum(1) for k in range(len(objs))], 1)
    np.testing.assert_allclose(via_cols, via_ctx, rtol=1e-6, atol=1e-9)
    assert via_ctx[:, 0].max() > 0  # the floor sees the lamp's stand-in
    b = si["bound_flux"]
    rho_max = 0.7
    moved = sum(abs(coarse.absorbed_flux[k] - fine.absorbed_flux[k]) for k in fine.absorbed_flux)
    assert moved <= 2 * b / (1 - rho_max) + coarse.residual_flux + fine.residual_flux + 1e-9 * 900
    first = coarse.decisions["balance"]["reflected_first_bounce"]
    rel = 2 * b / ((1 - rho_max) * first)
    # the bound itself is small: rows chosen for 0.001 of the first bounce; over all bounces the shot
    # flux is at most first / (1 - rho_max), so rel <= 2 x 0.001 / (1 - rho_max)^2
    assert rel <= 2 * 1e-3 / (1 - rho_max) ** 2
    # grids gather with the fine mesh: only the radiosities move, by rel
    for x, y in zip(coarse.grids, fine.grids):
        np.testing.assert_array_equal(x.e_direct, y.e_direct)
        np.testing.assert_allclose(x.e_indirect, y.e_indirect, rtol=rel, atol=1e-9)
    # a receiver patch's own row (stand-in) gathers E = sum_j F_ij B_j: the factors it changes sum
    # to at most f_i, each times at most the brightest radiosity behind the lamp, the ballast's:
    # B <= rho (E_direct + E_indirect) <= 0.5 x 1.5 x its largest direct irradiance (its indirect
    # light is far below half its direct: it faces the lamp at a few cm)
    sc = lamp_in_room()
    from solver.core.mesh import make_patches
    bp = make_patches(sc.objects[1].mesh)
    e_bal = compute_irradiance(sc.objects[0].mesh, bp.centroids + 1e-6 * bp.normals, bp.normals, flux_lm=900.0,
                               method="hemicube", resolution=32).irradiance
    b_max = 0.5 * 1.5 * e_bal.max()
    c = stand_in(sc.objects[0].mesh, 300)
    for x, y in zip(coarse.receivers, fine.receivers):
        np.testing.assert_array_equal(x.e_direct, y.e_direct)
        f = sphere_factors(x.points, x.normals, c.centre, c.radius)
        assert (np.abs(x.e_indirect - y.e_indirect) <= f * b_max + rel * y.e_indirect + 1e-9).all()


@pytest.mark.slow
def test_direct_stage_leaves_out_occluders_that_cannot_cover_the_lamp():
    """Points whose cone to the lamp's bounding sphere misses an occluder's bounding sphere run
    without it: the same numbers as compute_irradiance with every occluder (only the rounding of a
    different chunking: 1e-12)."""
    from solver.core.lamps import spiral_cfl
    lamps = [spiral_cfl(segments_around=8, segments_per_turn=16).transformed(offset=(x, 1.5, 2.0))
             for x in (0.9, 2.1)]
    sc = room_scene(lamps=(), patch=1.5, table=True)
    sc.objects[:0] = [SceneObject(f"L{k}", m, "emitter", flux_lm=900.0) for k, m in enumerate(lamps)]
    # points on the two end walls near the line through both lamps: each lamp partly hides the other
    off = np.array([[dy, dz] for dy in (0.0, 0.02, 0.04, 0.06) for dz in (0.0, 0.03, 0.06)])
    gp = np.concatenate([np.column_stack([np.full(len(off), x), 1.5 + off[:, 0], 2.0 + off[:, 1]])
                         for x in (0.01, 2.99)])
    gn = np.repeat([[1.0, 0, 0], [-1.0, 0, 0]], len(off), axis=0)
    sc.grids.append(Grid("Wall", gp, gn))
    r = solve_scene(sc, SolveSettings(method="focused", resolution=24, indirect=False))
    d = r.decisions["offset_m"]
    assert int(r.decisions["emitters"]["L0"]["occluders_skipped_per_point"].split()[0]) > 0
    for rec in r.receivers + r.grids:
        ref = sum(compute_irradiance(lamps[k], rec.points + d * rec.normals, rec.normals, flux_lm=900.0,
                                     occluders=(lamps[1 - k], sc.objects[-1].mesh), method="focused",
                                     resolution=24).irradiance for k in (0, 1))
        np.testing.assert_allclose(rec.e_direct, ref, rtol=1e-12, atol=1e-12)


@pytest.mark.slow
def test_accuracy_picks_the_resolution_and_its_estimate_is_honest():
    """accuracy = 0.02 on two coarse spirals (no reflection: E = E_direct): against a converged
    reference (focused 128: about 0.05 % on the spiral, a tenth of the error measured here) the
    combined estimate (rms^2 = sum_e W_e rms_e^2, W_e a lamp's mean share) must be at least the true
    RMS error and at most 3 times it
    (issue 11's honesty rule), and max at least the true worst error."""
    from solver.core.lamps import spiral_cfl
    lamps = [spiral_cfl(segments_around=8, segments_per_turn=16).transformed(offset=(x, 1.5, 2.0))
             for x in (0.9, 2.1)]
    sc = room_scene(rho=(0, 0, 0), table_rho=0.0, lamps=(), patch=1.5, table=True)
    sc.objects[:0] = [SceneObject(f"L{k}", m, "emitter", flux_lm=900.0) for k, m in enumerate(lamps)]
    r = solve_scene(sc, SolveSettings(accuracy=0.02))
    est = r.error_estimate
    assert set(est["per_emitter"]) == {"L0", "L1"} and est["indirect_share"] == 0.0
    assert r.decisions["emitters"]["L0"]["tolerance"] == 0.02
    ref = solve_scene(sc, SolveSettings(method="focused", resolution=128))
    e = np.concatenate([s.e for s in r.receivers + r.grids])
    e_ref = np.concatenate([s.e for s in ref.receivers + ref.grids])
    lit = e_ref > 1e-6 * e_ref.max()
    err = e[lit] / e_ref[lit] - 1
    true_rms = float(np.sqrt(np.mean(err ** 2)))
    assert true_rms <= est["rms"] <= 3 * true_rms, (true_rms, est)
    assert np.abs(err).max() <= est["max"]
    with pytest.raises(SolverError, match="accuracy"):
        solve_scene(sc, SolveSettings(accuracy=0.0))
    with pytest.raises(SolverError, match="accuracy"):
        solve_scene(sc, SolveSettings(accuracy=1.0))


def test_one_process_yields_within_each_stage():
    """In one process (Blender's modal operator steps scene_steps) every stage yields at least every
    SERIAL_BLOCK rows or points, so Cancel works within the form factors and the direct stage; a
    cancel there stops the solve."""
    sc = room_scene(patch=0.6, table=False)
    n_pts = sum(len(make_patches(o.mesh, o.patch_size_m)) for o in sc.objects[1:]) + len(sc.grids[0].points)
    assert n_pts > 2 * SERIAL_BLOCK
    seen = {}

    def progress(stage, done, total):
        seen.setdefault(stage.split()[0], []).append(done)
        return not (stage == "form factors" and len(seen["form"]) == 2)

    with pytest.raises(Cancelled, match="form factors"):
        solve_scene(sc, SolveSettings(method="hemicube", resolution=16, exchange_resolution=16, lamp_samples=8),
                    progress=progress)
    assert len(seen["direct"]) >= n_pts // SERIAL_BLOCK and seen["form"][0] <= SERIAL_BLOCK


def _square(z, up, name):
    v = np.array([[-0.5, -0.5, z], [0.5, -0.5, z], [0.5, 0.5, z], [-0.5, 0.5, z]])
    t = np.array([[0, 1, 2], [0, 2, 3]]) if up else np.array([[0, 2, 1], [0, 3, 2]])
    return Mesh(v, t, None, name)


def test_a_flat_reflecting_lamp_that_never_sees_itself():
    """A flat square lamp (rho 0.5) facing a floor (rho 0.5) 0.5 m below: the lamp has no self
    hits, which left its shot's received flux an integer array (a crash in Blender, issue found at
    the merge). The flat floor sees only the lamp: with a black lamp E_indirect is exactly 0; a grey
    lamp sends the floor's light back (E_indirect > 0, E_direct the same) and the balance closes."""
    def solve(rho_lamp):
        sc = Scene([SceneObject("Lamp", _square(0.5, False, "Lamp"), "emitter", flux_lm=1000.0,
                                reflectance=rho_lamp),
                    SceneObject("Floor", _square(0.0, True, "Floor"), "receiver", reflectance=0.5,
                                patch_size_m=0.25)], [])
        return solve_scene(sc, SolveSettings(method="hemicube", resolution=64))
    black, grey = solve(0.0), solve(0.5)
    f0, f1 = black.receivers[0], grey.receivers[0]
    np.testing.assert_allclose(f1.e_direct, f0.e_direct, rtol=1e-12)
    assert f0.e_indirect.max() == 0.0 and (f1.e_indirect > 0).all()
    assert abs(grey.balance_error) < 1e-9 * grey.emitted_flux
