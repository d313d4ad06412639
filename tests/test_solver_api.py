"""Escape efficiency, invariants, units, progress and cancel, determinism, bad input."""
from __future__ import annotations

import numpy as np
import pytest

from references import closed_forms as cf
import solver
from solver.formfactors.analytic import point_triangle_form_factors


def mesh(v, t, name="mesh"):
    return solver.mesh_from_arrays(np.asarray(v, float), np.asarray(t), name=name)[0]


def prism_tube(x0, r, m, z0, z1, nz):
    """Open prism tube (no caps) of m sides along z at (x0, 0), outward normals."""
    V, T = cf.cylinder_mesh(np.array([x0, 0, z0]), np.array([x0, 0, z1]), r, segments=m,
                            length_segments=nz, capped=False, scale="vertex")
    return V, T


# ---------------------------------------------------------------------------------------------
# escape efficiency
# ---------------------------------------------------------------------------------------------

def middle_ring_ff(method, m, resolution=None, every=1):
    """Mean form factor from the mid-length ring of tube 1 (r = 1) to tube 2 (gap s = 1), both
    400 r long; receivers at the centres of tube 1's facets (every k-th), mid-length."""
    v2, t2 = prism_tube(3.0, 1.0, m, -200, 200, 40)
    th = (np.arange(m) + 0.5) * 2 * np.pi / m
    apothem = np.cos(np.pi / m)
    nrm = np.column_stack([np.cos(th), np.sin(th), np.zeros(m)])
    pts = apothem * nrm
    r = solver.compute_irradiance(mesh(v2, t2), pts[::every], nrm[::every], exitance_w_m2=1.0,
                                  method=method, resolution=resolution)
    return r.irradiance.mean()


@pytest.mark.slow
def test_parallel_tubes_two_dimensional_closed_form():
    """Modest #35, r = 1, s = 1: F = 0.1106959696. The ring at mid-length of a 400 r tube misses the
    light beyond 200 r, a cos-weighted fraction of about (3/200)^2 / 2 = 1e-4; the prism's polygon
    error falls as 1/m^2 and Richardson (m = 64, 128) removes it. Tolerance 3e-4 relative."""
    exact = cf.infinite_parallel_cylinders(1.0, 1.0)
    assert exact == pytest.approx(0.1106959696, abs=6e-11)
    rich = (4 * middle_ring_ff("analytic", 128) - middle_ring_ff("analytic", 64)) / 3
    assert rich == pytest.approx(exact, rel=3e-4)
    # the hemicube on the same 64-gon agrees with analytic (exact for two convex tubes) to its
    # aliasing error: the other tube spans about N/3 pixels across
    a64 = middle_ring_ff("analytic", 64, every=8)
    h64 = middle_ring_ff("hemicube", 64, resolution=128, every=8)
    assert h64 == pytest.approx(a64, rel=4 * 0.58 * (128 / 3) ** -1.5)


@pytest.fixture(scope="module")
def twin_tubes():
    v1, t1 = prism_tube(0.0, 1.0, 32, 0, 40, 20)
    v2, t2 = prism_tube(3.0, 1.0, 32, 0, 40, 20)
    return mesh(np.vstack([v1, v2]), np.vstack([t1, t2 + len(v1)]))


@pytest.mark.slow
def test_escape_twin_tubes(twin_tubes):
    """compute_escape: each patch of one tube sees only the other tube, and both are convex, so
    analytic is exact for the mesh; the hemicube must agree within its aliasing error (the other
    tube spans about N/3 pixels). Without end losses F_self would be the 2-D 0.1107; a 40 r tube
    loses a few percent of that at its ends."""
    exact = solver.compute_escape(twin_tubes, method="analytic", max_samples=160)
    hemi = solver.compute_escape(twin_tubes, method="hemicube", resolution=128, max_samples=160)
    assert exact.samples == hemi.samples == 160
    assert np.array_equal(exact.sample_indices, hemi.sample_indices)
    assert hemi.self_form_factor == pytest.approx(exact.self_form_factor, rel=4 * 0.58 * (128 / 3) ** -1.5)
    every = solver.compute_escape(twin_tubes, method="analytic")
    assert every.samples == len(twin_tubes.triangles) and every.standard_error == 0.0
    assert 0.095 < every.self_form_factor < 0.1107  # end losses only reduce it
    assert every.escape_fraction == pytest.approx(1 - every.self_form_factor)
    # the sample's own stated error covers its distance from the all-patch value
    assert abs(exact.self_form_factor - every.self_form_factor) < 4 * exact.standard_error


@pytest.mark.parametrize("shape", ["sphere", "box"])
def test_convex_emitter_escapes_fully(shape):
    if shape == "sphere":
        v, t = cf.sphere_mesh(np.zeros(3), 0.02, subdivisions=2)
    else:
        v, t = cf.cylinder_mesh(np.zeros(3), np.array([0, 0, 0.05]), 0.02, segments=4, capped=True)
    m = mesh(v, t)
    for method in ("hemicube", "hybrid", "analytic"):
        e = solver.compute_escape(m, method=method, resolution=32)
        assert e.self_form_factor == 0.0 and e.escape_fraction == 1.0


@pytest.mark.slow
def test_spiral_escape_in_published_range():
    """The bundled spiral intercepts 30-45 % of its own light (a Monte Carlo estimate on
    comparable spirals; 0.40 by the exact global lines, tests/test_lines.py); hemicube and hybrid agree with each other within 1 %."""
    from solver.core.lamps import spiral_cfl
    lamp = spiral_cfl()
    h = solver.compute_escape(lamp, method="hemicube", resolution=64, max_samples=150)
    y = solver.compute_escape(lamp, method="hybrid", resolution=64, max_samples=150)
    assert 0.30 < h.self_form_factor < 0.47
    assert y.self_form_factor == pytest.approx(h.self_form_factor, rel=0.01)


# ---------------------------------------------------------------------------------------------
# invariants
# ---------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_form_factors_bounded_on_lamp():
    from solver.core.lamps import spiral_cfl
    lamp = spiral_cfl()
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(24, 3)) * 0.1
    nrm = rng.normal(size=(24, 3))
    for method in ("analytic", "hemicube", "focused", "hybrid", "paper"):
        r = solver.compute_irradiance(lamp, pts, nrm, exitance_w_m2=1.0, method=method, resolution=32,
                                      keep_matrix=True)
        assert (r.matrix >= 0).all() and (r.form_factor <= 1 + 1e-12).all()
        assert np.isfinite(r.irradiance).all()


@pytest.mark.slow
def test_reciprocity_between_patches():
    """A_i F_ij = A_j F_ji for two tilted unit squares, each factor the area average of the point
    factors over a 12 x 12 Gauss-Legendre grid (analytic to 1e-9; hemicube within its error)."""
    xg, wg = np.polynomial.legendre.leggauss(12)
    s, tt = np.meshgrid((xg + 1) / 2, (xg + 1) / 2)
    w = np.outer(wg, wg).ravel() / 4

    def grid(corner, a, b):
        return corner + s.ravel()[:, None] * a + tt.ravel()[:, None] * b

    A = (np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
    B = (np.array([0.2, -0.3, 0.8]), np.array([0.9, 0, 0.3]), np.array([0, 1.1, 0.2]))
    def square(c, a, b, facing):
        v = np.array([c, c + a, c + a + b, c + b])
        t = np.array([[0, 1, 2], [0, 2, 3]])
        n = np.cross(a, b)
        if np.dot(n, facing - c) < 0:
            t = t[:, ::-1]
        return v, t, n / np.linalg.norm(n) * np.sign(np.dot(n, facing - c))
    va, ta, na = square(*A, facing=B[0] + 0.5 * (B[1] + B[2]))
    vb, tb, nb = square(*B, facing=A[0] + 0.5 * (A[1] + A[2]))
    area_a, area_b = np.linalg.norm(np.cross(A[1], A[2])), np.linalg.norm(np.cross(B[1], B[2]))
    for method, rel in [("analytic", 1e-9), ("hemicube", 3e-3)]:
        fab = solver.compute_irradiance(mesh(vb, tb), grid(*A), np.tile(na, (144, 1)), exitance_w_m2=1.0,
                                        method=method, resolution=256).irradiance @ w
        fba = solver.compute_irradiance(mesh(va, ta), grid(*B), np.tile(nb, (144, 1)), exitance_w_m2=1.0,
                                        method=method, resolution=256).irradiance @ w
        assert area_a * fab == pytest.approx(area_b * fba, rel=rel), method


# ---------------------------------------------------------------------------------------------
# units, per-patch exitance, eq. 4 energy per emitter patch
# ---------------------------------------------------------------------------------------------

def square_scene():
    v = np.array([[-.5, -.5, 1], [-.5, .5, 1], [.5, .5, 1], [.5, -.5, 1]])
    return mesh(v, [[0, 1, 2], [0, 2, 3]]), np.zeros((1, 3)), np.array([[0, 0, 1.0]])


def test_units_and_flux():
    em, p, n = square_scene()
    F = 0.2394564705
    r = solver.compute_irradiance(em, p, n, flux_lm=1000.0, method="analytic")
    assert r.unit == "lux" and r.irradiance[0] == pytest.approx(1000.0 * F, rel=1e-9)  # area 1 m^2
    r = solver.compute_irradiance(em, p, n, flux_w=2.0, method="analytic")
    assert r.unit == "W/m2" and r.irradiance[0] == pytest.approx(2.0 * F, rel=1e-9)
    r = solver.compute_irradiance(em, p, n, patch_exitance=[3.0, 0.0], method="analytic", keep_matrix=True)
    assert r.irradiance[0] == pytest.approx(3.0 * r.matrix[0, 0], rel=1e-12)
    assert r.patch_irradiance_sum == pytest.approx([3.0 * r.matrix[0, 0], 0.0])


def test_emitter_patching_does_not_change_the_answer():
    em, p, n = square_scene()
    a = solver.compute_irradiance(em, p, n, exitance_w_m2=1.0, method="analytic")
    b = solver.compute_irradiance(em, p, n, exitance_w_m2=1.0, method="analytic", emitter_patch_size_m=0.1)
    assert len(b.patch_irradiance_sum) == 2 * 15 ** 2  # the diagonal (sqrt 2) sets n = 15
    assert b.irradiance[0] == pytest.approx(a.irradiance[0], rel=1e-12)


# ---------------------------------------------------------------------------------------------
# progress, cancel, chunking
# ---------------------------------------------------------------------------------------------

def test_progress_and_cancel():
    from solver.core.lamps import spiral_cfl
    lamp = spiral_cfl()
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.3, 0.3, (40, 3)) + [0, 0, -0.4]
    nrm = np.tile([0, 0, 1.0], (40, 1))
    seen = []
    r = solver.compute_irradiance(lamp, pts, nrm, flux_lm=900, method="focused", resolution=16, chunk=7,
                                  progress=lambda d, t: seen.append((d, t)))
    assert seen == [(min(k + 7, 40), 40) for k in range(0, 40, 7)]
    calls = []

    def stop_at_two(d, t):
        calls.append(d)
        return len(calls) < 2

    with pytest.raises(solver.Cancelled):
        solver.compute_irradiance(lamp, pts, nrm, flux_lm=900, method="focused", resolution=16, chunk=7,
                                  progress=stop_at_two)
    assert calls == [7, 14]
    # chunking does not change any receiver's value (the command line's --workers relies on it)
    for chunk in (1, 13):
        again = solver.compute_irradiance(lamp, pts, nrm, flux_lm=900, method="focused", resolution=16, chunk=chunk)
        assert np.array_equal(again.irradiance, r.irradiance)


def test_steps_generator_returns_result():
    em, p, n = square_scene()
    gen = solver.irradiance_steps(em, p, n, exitance_w_m2=1.0, method="analytic")
    assert next(gen) == (1, 1)
    with pytest.raises(StopIteration) as stop:
        next(gen)
    assert stop.value.value.irradiance[0] == pytest.approx(0.2394564705, rel=1e-9)


# ---------------------------------------------------------------------------------------------
# bad input: clear errors
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs,message", [
    (dict(method="raytrace", exitance_w_m2=1.0), "unknown method"),
    (dict(method="hemicube", resolution=4, exitance_w_m2=1.0), "outside the supported range"),
    (dict(method="hemicube", resolution=5000, exitance_w_m2=1.0), "outside the supported range"),
    (dict(method="hemicube", resolution=64.5, exitance_w_m2=1.0), "must be an integer"),
    (dict(flux_lm=0.0), "positive"),
    (dict(flux_lm=-5.0), "positive"),
    (dict(flux_w=float("nan")), "positive"),
    (dict(), "exactly one"),
    (dict(flux_lm=1.0, flux_w=1.0), "exactly one"),
])
def test_bad_arguments(kwargs, message):
    em, p, n = square_scene()
    with pytest.raises(solver.SolverError, match=message):
        solver.compute_irradiance(em, p, n, **kwargs)


def test_bad_receivers():
    em, p, n = square_scene()
    with pytest.raises(solver.SolverError, match="non-finite"):
        solver.compute_irradiance(em, [[0, 0, np.nan]], n, exitance_w_m2=1.0)
    with pytest.raises(solver.SolverError, match="zero-length normal"):
        solver.compute_irradiance(em, p, [[0, 0, 0]], exitance_w_m2=1.0)
    with pytest.raises(solver.SolverError, match="shape"):
        solver.compute_irradiance(em, [1, 2, 3], n, exitance_w_m2=1.0)


def test_mesh_cleaning_and_refusal():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 2, 2], [np.nan, 0, 0], [5, 5, 5.0]])
    t = np.array([[0, 1, 2], [0, 1, 1], [0, 1, 4], [0, 0, 0]])
    m, rep = solver.mesh_from_arrays(v, t)
    assert len(m.triangles) == 1
    assert (rep.nonfinite_triangles, rep.degenerate_triangles) == (1, 2)
    assert rep.unreferenced_vertices == 3  # (2,2,2), NaN vertex, (5,5,5)
    with pytest.raises(solver.SolverError, match="no triangle"):
        solver.mesh_from_arrays(v, [[0, 1, 1]])
    with pytest.raises(solver.SolverError, match="out of range"):
        solver.mesh_from_arrays(v, [[0, 1, 9]])


def test_inverted_lamp_is_detected():
    from solver.core.lamps import spiral_cfl
    lamp = spiral_cfl()
    assert solver.orientation(lamp) == "outward"
    inverted = solver.Mesh(lamp.vertices, lamp.triangles[:, ::-1].copy())
    assert solver.orientation(inverted) == "inward"
    assert solver.is_closed(lamp) and solver.is_closed(inverted)


def test_patching_respects_edge_length():
    em, _, _ = square_scene()
    p = solver.make_patches(em, 0.07)
    edges = np.linalg.norm(p.corners - np.roll(p.corners, 1, axis=1), axis=2)
    assert edges.max() <= 0.07 + 1e-12
    assert p.areas.sum() == pytest.approx(1.0, rel=1e-12)
    assert (p.normals @ [0, 0, -1] > 1 - 1e-12).all()
