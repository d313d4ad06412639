"""Far-field photometry (solver/solves/photometry.py) against closed forms and an independent method.

References and tolerances:
- Pixel noise: a view counts pixel centres inside the silhouette; with the grid offset varying from
  view to view (ortho.py) the count is unbiased and its error per view is a few edge pixels. Measured
  on a 10 cm sphere: std of I over directions 0.39 % at n = 32, 0.14 % at 64, 0.065 % at 128 (facets
  included). Per-direction tolerances below are 1 % of I_max at n = 64 (7 sigma), flux tolerances
  0.2 % (the flux averages hundreds of views).
- Facets: a regular 64-gon's projected width varies by 1 - cos(pi / 64) = 0.12 %; icosphere level 3
  scaled to the sphere's area: projected area within 0.3 % of pi r^2 (closed_forms.sphere_mesh).
- Quadrature (flux_integral): exact for I = a + b cos(gamma); for the cylinder's sin(gamma) term,
  piecewise linear in cos(gamma) at 5 degrees is within 0.1 % (photometry.md section 4).
"""
from __future__ import annotations

import numpy as np
import pytest

from solver import SolverError, mesh_from_arrays
from solver.lamps import spiral_cfl
from solver.solves.escape import compute_escape
from solver.solves.photometry import (beam_angle, compute_photometry, flux_integral, type_c_angles,
                                      type_c_direction)
from tests.closed_forms import cylinder_mesh, disk_mesh, sphere_mesh

FLUX = 1000.0


def _mesh(vt, name="lamp"):
    return mesh_from_arrays(*vt, name=name)[0]


def _box(size, rot=np.eye(3)):
    """Closed box with outward normals, half sizes size/2, rotated by rot."""
    s = np.asarray(size) / 2.0
    v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * s
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    t = []
    for a, b, c, d in quads:
        t += [(a, b, c), (a, c, d)]
    return _mesh((v @ rot.T, np.array(t)), "box")


def _rot(axis, deg):
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def test_type_c_convention():
    # photometry.md section 1: gamma 0 = nadir (-z), C0 = +x, C90 = +y, gamma 180 = +z
    np.testing.assert_allclose(type_c_direction(0.0, 0.0), [0, 0, -1], atol=1e-15)
    np.testing.assert_allclose(type_c_direction(0.0, 90.0), [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(type_c_direction(90.0, 90.0), [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(type_c_direction(270.0, 45.0), [0, -np.sqrt(0.5), -np.sqrt(0.5)], atol=1e-15)
    c, g = type_c_angles(type_c_direction(123.0, 37.0))
    assert abs(c - 123.0) < 1e-9 and abs(g - 37.0) < 1e-9


def test_flux_integral_exact_for_linear_in_cos():
    g = np.arange(0, 181, 10.0)
    table = np.tile(3.0 + 2.0 * np.cos(np.radians(g)), (8, 1))  # integral 4 pi a
    assert abs(flux_integral(g, table) - 4 * np.pi * 3.0) < 1e-12
    disk = np.tile(np.maximum(np.cos(np.radians(g)), 0.0), (4, 1))  # integral pi I0
    assert abs(flux_integral(g, disk) - np.pi) < 1e-12


def test_sphere_lamp_is_isotropic():
    lamp = _mesh(sphere_mesh((0.3, -0.2, 1.0), 0.04, 3, scale="area"))
    r = compute_photometry(lamp, flux_lm=FLUX, c_step_deg=30, gamma_step_deg=10, resolution=64)
    ref = FLUX / (4 * np.pi)
    assert np.abs(r.intensity_cd / ref - 1).max() < 0.01
    assert abs(r.flux_out / FLUX - 1) < 0.002 and abs(r.efficiency - 1) < 0.002
    assert r.symmetry == "rotational" and r.unit == "cd"
    assert r.beam_angle_deg is None  # never falls to 50 %
    np.testing.assert_allclose(r.photometric_centre, [0.3, -0.2, 1.0], atol=1e-3)


def test_flat_disk_cosine_one_sided():
    rad = 0.05
    lamp = _mesh(disk_mesh((0, 0, 0), (0, 0, -1), rad, 64))  # faces down, emits from the front only
    r = compute_photometry(lamp, flux_w=10.0, c_step_deg=15, gamma_step_deg=5, resolution=64)
    i0 = 10.0 / np.pi  # L A = (Phi / (pi A)) A
    g = np.radians(r.gamma_angles_deg)
    ref = i0 * np.maximum(np.cos(g), 0.0)
    assert r.unit == "W/sr"
    assert np.abs(r.intensity_cd - ref[None, :]).max() < 0.01 * i0
    assert np.all(r.intensity_cd[:, r.gamma_angles_deg > 90] == 0.0)  # the back does not emit
    assert abs(r.flux_out / 10.0 - 1) < 0.002
    assert r.symmetry == "rotational"
    assert abs(r.beam_angle_deg - 120.0) < 1.0  # cos = 0.5 at 60 degrees either side


def test_capped_cylinder():
    rad, h, seg = 0.02, 0.06, 64
    lamp = _mesh(cylinder_mesh((0, 0, -h / 2), (0, 0, h / 2), rad, seg, scale="perimeter"))
    r = compute_photometry(lamp, flux_lm=FLUX, c_step_deg=15, gamma_step_deg=5, resolution=64)
    area = float(mesh_area(lamp))
    L = FLUX / area / np.pi
    cap = 0.5 * seg * (rad * np.pi / (seg * np.sin(np.pi / seg))) ** 2 * np.sin(2 * np.pi / seg)
    g = np.radians(r.gamma_angles_deg)
    ref = L * (2 * rad * h * np.sin(g) + cap * np.abs(np.cos(g)))  # photometry.md section 8
    assert np.abs(r.intensity_cd - ref[None, :]).max() < 0.01 * ref.max()
    assert abs(r.flux_out / FLUX - 1) < 0.002


def mesh_area(m):
    c = m.corners
    return 0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1).sum()


def test_rotated_box_orientation():
    """A bar along x, tilted (Ry 20, then Rz 30), closed and convex: each pair of opposite faces
    shows one face, I(d) = L (A_1 |d.e1| + A_2 |d.e2| + A_3 |d.e3|), e_k the bar's rotated axes
    and A_k its face areas. A C or gamma convention error would
    rotate or mirror the table away from this: its mirror image about C0-C180 differs from it
    by 45 % of I_max. Pixels: the bar is only 8-15 pixels thick at n = 128 (pixel 1 mm), one
    mis-counted pixel row along its 12 cm edge is ~1 % of its area; measured max 1.2 % (std
    0.11 %) at n = 128, 0.34 % at 256; tolerance 2 %."""
    size = np.array([0.12, 0.03, 0.015])
    rot = _rot("z", 30.0) @ _rot("y", 20.0)
    lamp = _box(size, rot)
    r = compute_photometry(lamp, flux_lm=FLUX, c_step_deg=10, gamma_step_deg=5, resolution=128)
    faces = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]])
    L = FLUX / (2 * faces.sum()) / np.pi
    d = type_c_direction(r.c_angles_deg[:, None], r.gamma_angles_deg[None, :])
    ref = L * (np.abs(d @ rot) * faces).sum(-1)
    assert np.abs(r.intensity_cd - ref).max() < 0.02 * ref.max()
    assert r.symmetry == "none"


def test_tilted_panel_maximum_in_predicted_plane():
    # a one-sided panel facing (C, gamma) = (120, 30): the maximum is along its normal
    normal = type_c_direction(120.0, 30.0)
    lamp = _mesh(disk_mesh((0, 0, 0), normal, 0.03, 32))
    r = compute_photometry(lamp, flux_lm=FLUX, c_step_deg=10, gamma_step_deg=5, resolution=64)
    assert r.max_direction_deg == (120.0, 30.0)
    # the panel tilted in the x-z plane only (C = 0) is mirror symmetric about C0-C180
    lamp2 = _mesh(disk_mesh((0, 0, 0), type_c_direction(0.0, 30.0), 0.03, 32))
    r2 = compute_photometry(lamp2, flux_lm=FLUX, c_step_deg=10, gamma_step_deg=5, resolution=64)
    assert r2.symmetry == "bilateral" and r2.max_direction_deg == (0.0, 30.0)


def test_box_symmetries_detected_and_chosen():
    box = _box([0.08, 0.04, 0.02])
    r = compute_photometry(box, flux_lm=FLUX, c_step_deg=15, gamma_step_deg=10, resolution=48)
    assert r.symmetry == "quadrant"
    q = compute_photometry(box, flux_lm=FLUX, c_step_deg=15, gamma_step_deg=10, resolution=48,
                           symmetry="quadrant")
    assert q.decisions["directions_rendered"] < r.decisions["directions_rendered"] / 3
    assert np.abs(q.intensity_cd - r.intensity_cd).max() < 0.01 * r.max_intensity_cd


def test_self_shadowing_lamp_flux_equals_escape():
    """Two independent computations of the flux leaving a self-shadowing spiral: the integral of
    the far-field table (orthographic views, this module) and escape x emitted (hemicube form
    factors from receivers on the lamp's own patches, solves/escape.py). Tolerance: 3 x the
    escape's sampling standard error plus 0.3 % for pixels and quadrature (measured on this mesh:
    photometry n 64 vs 128 differ by 4e-6, C 10 / gamma 5 vs C 5 / gamma 2.5 by 1.4e-4; escape
    hemicube 64 vs 128 by 1.4e-5)."""
    lamp = spiral_cfl(segments_per_turn=16, segments_around=8)
    r = compute_photometry(lamp, flux_lm=FLUX, c_step_deg=10, gamma_step_deg=5, resolution=64)
    e = compute_escape(lamp, resolution=64, max_samples=500)
    tol = 3 * e.standard_error + 0.003
    assert 0.5 < r.efficiency < 0.7  # it does shadow itself
    assert abs(r.efficiency - e.escape_fraction) < tol, (r.efficiency, e.escape_fraction, tol)


def test_occluder_blocks():
    # a disk lamp facing down with an opaque plate below it: nothing reaches the lower hemisphere
    lamp = _mesh(disk_mesh((0, 0, 0), (0, 0, -1), 0.02, 32))
    plate = _mesh(disk_mesh((0, 0, -0.01), (0, 0, 1), 0.2, 32), "plate")
    r = compute_photometry(lamp, flux_lm=FLUX, occluders=(plate,), c_step_deg=30, gamma_step_deg=10,
                           resolution=32)
    assert r.intensity_cd.max() == 0.0 and r.efficiency == 0.0


def test_beam_angle_helper():
    g = np.arange(0, 181, 1.0)
    c = np.arange(0, 360, 90.0)
    table = np.tile(np.exp(-(g / 20.0) ** 2), (4, 1))  # half at 20 sqrt(ln 2) = 16.65 degrees
    assert abs(beam_angle(c, g, table) - 2 * 20 * np.sqrt(np.log(2))) < 0.05


@pytest.mark.parametrize("kw, msg", [
    (dict(c_step_deg=7.0), "divide 360"), (dict(gamma_step_deg=0), "positive"),
    (dict(symmetry="diagonal"), "unknown symmetry"), (dict(resolution=4), "resolution"),
    (dict(c_step_deg=120.0, symmetry="quadrant"), "dividing 90"), (dict(flux_lm=None), "exactly one"),
])
def test_bad_input(kw, msg):
    lamp = _box([0.02, 0.02, 0.02])
    args = dict(flux_lm=FLUX)
    args.update(kw)
    with pytest.raises(SolverError, match=msg):
        compute_photometry(lamp, **args)
