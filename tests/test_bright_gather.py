"""The final gather of small bright patches (solves/radiosity/gather.py: bright_objects, bright_gather).

A 4 cm plate 2 m above a grid is lit on its underside by a one-sided lamp beside it that the grid
cannot see (so E_direct = 0 there and all of E is the plate's reflected light). Seen from the grid
the plate covers about 0.6 pixels of the exchange hemicube at 64, so the hemicube's final gather
gets each point's value in whole pixels or not at all; the focused gather must match the exact
gather of the same patch radiosities, E(x) = sum_j B_j F(x -> j) with Lambert's closed-form
point-to-polygon factors (Baum, Rushmeier & Winget 1989; nothing blocks: the lamp is 6 cm beside every line of
sight, checked below).

Tolerances, derived:
- The plate's share of E on the grid is 1, so its gather runs at BRIGHT_ACCURACY_SHARE x the
  accuracy: 0.5 x 0.005 = 0.25 % RMS target; the pilot's estimate is at most about 3 x the true
  error and the true error at most the estimate (tests/test_accuracy.py), so RMS <= 1 % and the
  error within 3 x the reported estimate + 0.1 % (the analytic factors are exact to 1e-12).
- Without the focused gather the hemicube errs by far more (measured 152 % RMS per point and +73 %
  on the mean when this was written; the focused gather 0.12 % against its estimate 0.15 %): the
  test asserts > 10 %, so it fails if the focused gather is not used.
- The energy balance does not depend on the final gather: identical to the last bit.
"""
from __future__ import annotations

import numpy as np

from solver.formfactors.analytic import point_triangle_form_factors
from solver.core.mesh import Mesh, triangle_geometry
from solver.core.scene import Grid, Scene, SceneObject, SolveSettings
from solver.solves.radiosity import solve_scene


def square(centre, half, normal_axis_sign, name):
    """A one-sided square in a z = const plane, facing +z (sign 1) or -z (sign -1)."""
    cx, cy, cz = centre
    v = np.array([[cx - half, cy - half, cz], [cx + half, cy - half, cz], [cx + half, cy + half, cz],
                  [cx - half, cy + half, cz]])
    t = np.array([[0, 1, 2], [0, 2, 3]]) if normal_axis_sign > 0 else np.array([[0, 2, 1], [0, 3, 2]])
    return Mesh(v, t, name=name)


def tilted_lamp():
    """A 2 cm one-sided square at (0.1, 0, 1.95) facing the plate's centre (0, 0, 2)."""
    n = np.array([-0.1, 0.0, 0.05])
    n /= np.linalg.norm(n)
    u = np.array([0.0, 1.0, 0.0])
    w = np.cross(u, n)
    c = np.array([0.1, 0.0, 1.95])
    v = np.array([c + 0.01 * (a * w + b * u) for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    t = np.array([[0, 1, 2], [0, 2, 3]])
    if np.cross(v[1] - v[0], v[2] - v[0]) @ n < 0:
        t = t[:, ::-1]
    return Mesh(v, t, name="Lamp")


def plate_scene():
    xs = np.linspace(-0.8, 0.8, 7)
    pts = np.array([[x, y, 0.0] for x in xs for y in xs])
    grid = Grid("Grid", pts, np.tile([0.0, 0.0, 1.0], (len(pts), 1)))
    return Scene(objects=[
        SceneObject("Lamp", tilted_lamp(), role="emitter", flux_lm=1000.0),
        SceneObject("Plate", square((0.0, 0.0, 2.0), 0.02, -1, "Plate"), role="occluder", reflectance=0.5,
                    patch_size_m=0.01)], grids=[grid])


def exact_gather(result, scene):
    pr = result.patch_radiosity
    plate = [o.name for o in scene.objects].index("Plate")
    sel = pr["object"] == plate
    corners = pr["corners"][sel]
    _, nrm, _ = triangle_geometry(corners)
    g = scene.grids[0]
    f = point_triangle_form_factors(g.points, g.normals, corners, nrm)
    return f @ pr["radiosity"][sel]


def test_lines_of_sight_miss_the_lamp():
    """Every segment from a grid point to the plate passes >= 4 cm from the lamp's square."""
    s = plate_scene()
    lamp = s.objects[0].mesh.vertices
    g = s.grids[0].points
    for q in s.objects[1].mesh.vertices:
        for p in g:
            t = (lamp[:, 2].mean() - p[2]) / (q[2] - p[2])
            x = p + t * (q - p)
            assert np.linalg.norm(x[:2] - lamp[:, :2].mean(0)) > 0.04


def test_focused_gather_matches_the_exact_gather_and_hemicube_pixels_do_not():
    s = plate_scene()
    on = solve_scene(s, SolveSettings(accuracy=0.005))
    off = solve_scene(s, SolveSettings(accuracy=0.005, bright_gather=False))
    g_on, g_off = on.grids[0], off.grids[0]
    assert np.all(g_on.e_direct == 0) and np.all(g_off.e_direct == 0)
    ref = exact_gather(on, s)
    assert ref.min() > 0
    dec = on.decisions["exchange"]["bright_gather"]["Plate"]
    assert dec["gather"].startswith("focused") and dec["share_of_e"] > 0.99
    err_on = np.sqrt(np.mean(((g_on.e_indirect - ref) / ref) ** 2))
    err_off = np.sqrt(np.mean(((g_off.e_indirect - ref) / ref) ** 2))
    assert err_on <= 0.01, err_on
    assert err_on <= 3 * dec["error_estimate"]["rms"] + 1e-3
    assert err_off > 0.10, err_off
    assert "bright_gather" not in off.decisions.get("exchange", {})
    # the balance comes from the shooting, not from the final gather
    assert on.absorbed_flux == off.absorbed_flux and on.escaped_flux == off.escaped_flux
    assert on.residual_flux == off.residual_flux


def test_large_or_faint_objects_stay_in_the_hemicube_gather():
    """The same plate 1.6 m wide (seen in thousands of pixels) is left to the hemicube."""
    s = plate_scene()
    s.objects[1] = SceneObject("Plate", square((0.0, 0.0, 2.0), 0.8, -1, "Plate"), role="occluder",
                               reflectance=0.5, patch_size_m=0.4)
    s.objects[0] = SceneObject("Lamp", tilted_lamp().transformed(offset=(0.8, 0.0, 0.0)), role="emitter",
                               flux_lm=1000.0)
    r = solve_scene(s, SolveSettings(accuracy=0.005))
    dec = r.decisions["exchange"]["bright_gather"]["Plate"]
    assert dec["gather"].startswith("hemicube pixels: seen in"), dec
