"""Calibration smoke test for the peer solvers (bench/peers.py). Manual, not part of the suite.

Run it explicitly (about 30 s on 2 cores):

    .venv/bin/python -m pytest bench/test_peers_smoke.py -q

It is skipped unless this file is named on the command line or HEMILUX_PEER_SMOKE=1 is set, so a
bare ``pytest`` from the repository root (which would otherwise recurse into bench/) does not run
it; each peer is skipped when bpy, pyradiance or mitsuba is not installed.
"""
from __future__ import annotations

import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import peers  # noqa: E402

_explicit = any("test_peers_smoke" in a for a in sys.argv) or os.environ.get("HEMILUX_PEER_SMOKE")
pytestmark = pytest.mark.skipif(not _explicit, reason="manual peer smoke test: name the file "
                                "on the command line or set HEMILUX_PEER_SMOKE=1")

F = peers.SQUARE_F


def _need(mod):
    pytest.importorskip(mod)


def _replicated_square(n):
    V, T, P, N = peers.square_case()
    return V, T, np.repeat(P, n, 0), np.repeat(N, n, 0)


def test_exact_reference_square_and_sphere():
    V, T, P, N = peers.square_case()
    assert peers.unoccluded_form_factor(V, T, P, N)[0] == pytest.approx(F, rel=1e-9)
    assert peers.unoccluded_form_factor(V, T[:, ::-1], P, N)[0] == 0.0
    V, T, P, N = peers.sphere_case(level=4, n_points=4)
    ex = peers.unoccluded_form_factor(V, T, P, N)
    assert np.allclose(ex, 0.01, rtol=2e-3)          # (r/h)^2, faceting -0.12 %


def test_cycles_calibration_square():
    """Baked DIFFUSE/DIRECT value with emission strength 1 = F; noise falls with samples."""
    _need("bpy")
    V, T, P, N = _replicated_square(100)           # 100 independent bake points (seed = vertex)
    rms = {}
    for s in (64, 1024):
        f, secs, info = peers.cycles_form_factor(V, T, P, N, samples=s)
        e = f / F - 1
        rms[s] = np.sqrt(np.mean(e ** 2))
        assert abs(e.mean()) < 4 * e.std() / np.sqrt(len(e)) + 3e-4, (s, e.mean())
        assert info["bake_points"] == 300           # identical points: one triangle each
    assert rms[1024] < 1.5e-3
    assert rms[64] / rms[1024] > 3.0                # >= 1/sqrt(N) (Sobol QMC: ~6 measured)


def test_cycles_one_sided_and_packed_layout():
    _need("bpy")
    V, T, P, N = _replicated_square(10)
    f, _, _ = peers.cycles_form_factor(V, T[:, ::-1], P, N, samples=64, one_sided=True)
    assert np.all(f == 0.0)                          # back side of the emitter: dark
    f, _, _ = peers.cycles_form_factor(V, T[:, ::-1], P, N, samples=64, one_sided=False)
    assert f.mean() == pytest.approx(F, rel=0.05)    # Cycles' Emission shader is two-sided
    x = np.linspace(-0.4, 0.4, 6)
    X, Y = np.meshgrid(x, x)
    P = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], 1)
    N = np.tile([0.0, 0.0, 1.0], (len(P), 1))
    ex = peers.unoccluded_form_factor(V, T, P, N)
    f, _, info = peers.cycles_form_factor(V, T, P, N, samples=1024, layout="packed")
    assert info["bake_points"] < 2 * len(P)         # mostly 3 receivers per triangle
    assert np.sqrt(np.mean((f / ex - 1) ** 2)) < 3e-3


def test_radiance_square_both_routes():
    _need("pyradiance")
    V, T, P, N = peers.square_case()
    f, _, _ = peers.radiance_form_factor(V, T, P, N, route="light")
    assert f[0] / F - 1 == pytest.approx(0.130, abs=0.01)    # 2 big polygons: +13 % bias
    f, _, _ = peers.radiance_form_factor(V, T, P, N, route="light", subdivide=32)
    assert f[0] == pytest.approx(F, rel=3e-4)
    V, T, P, N = _replicated_square(50)
    f, _, _ = peers.radiance_form_factor(V, T, P, N, route="glow", ad=4096, as_=2048)
    e = f / F - 1
    assert abs(e.mean()) < 1.5e-3 and np.sqrt(np.mean(e ** 2)) < 4e-3
    for route in ("light", "glow"):                  # back side: dark
        f, _, _ = peers.radiance_form_factor(V[:4], T[:, ::-1], P[:2], N[:2], route=route)
        assert np.all(f == 0.0)


def test_radiance_closed_sphere_and_scale():
    _need("pyradiance")
    V, T, P, N = peers.sphere_case(level=3, n_points=8)
    ex = peers.unoccluded_form_factor(V, T, P, N)
    for s in (0.1, 1.0):                             # 1 cm and 10 cm spheres
        f, _, info = peers.radiance_form_factor(V * s, T, P * s, N, route="light")
        assert np.allclose(f, ex, rtol=1e-5), (s, info["scale"])
    f, _, _ = peers.radiance_form_factor(V * 0.1, T, P * 0.1, N, route="light", scale=1.0)
    assert np.all(f < 0.5 * ex)                      # Radiance in metres at mm scale: broken


def test_cycles_closed_sphere():
    _need("bpy")
    V, T, P, N = peers.sphere_case(level=3, n_points=8)
    ex = np.repeat(peers.unoccluded_form_factor(V, T, P, N), 10)
    f, _, _ = peers.cycles_form_factor(V, T, np.repeat(P, 10, 0), np.repeat(N, 10, 0),
                                       samples=1024)
    e = f / ex - 1
    assert abs(e.mean()) < 2e-3 and np.sqrt(np.mean(e ** 2)) < 8e-3


# ---------------------------------------------------------------------------------------------
# Mitsuba 3 (mitsuba_irradiance): each check against a closed form, tolerances in standard errors
# of its own estimate (4 SE: a false alarm once in ~16,000 per value) plus the exact value's own
# discretisation where there is one


def _disk_case():
    from references import closed_forms as cf
    V, T = cf.disk_mesh([0, 0, 1.0], [0, 0, -1], 0.5, 256)   # equal-area 256-gon: F to 1e-9 of the disk
    a = np.array([0.0, 0.3, 0.6, 1.0])
    P = np.stack([a, 0 * a, 0 * a], 1)
    return V, T, P, np.tile([0.0, 0.0, 1.0], (len(P), 1)), cf.element_to_parallel_disk_offset(1.0, 0.5, a)


def test_mitsuba_disk_and_sphere_direct():
    """E_direct of an exitance-1 emitter is its form factor: a disk over a plane (Modest #13, on
    and off axis, under and beyond the rim) and a faceted sphere (exact: Lambert's contour
    integral over its front faces; a convex emitter hides none of them)."""
    _need("mitsuba")
    V, T, P, N, exact = _disk_case()
    f, secs, info = peers.mitsuba_form_factor(V, T, P, N, samples=1 << 15, seed=1)
    assert np.all(np.abs(f - exact) < 4 * info["se"]), (f / exact - 1, info["se"] / exact)
    assert np.all(info["se"] / exact < 3e-3)                  # it measured something
    V, T, P, N = peers.sphere_case(level=3, n_points=8)
    exact = peers.unoccluded_form_factor(V, T, P, N)
    f, _, info = peers.mitsuba_form_factor(V, T, P, N, samples=1 << 15, seed=2)
    assert np.all(np.abs(f - exact) < 4 * info["se"]), (f / exact - 1, info["se"] / exact)


def test_mitsuba_one_sided():
    """Back sides are black: an emitter facing away gives nothing, and a reflector seen from
    behind reflects nothing (a lamp under a flipped, reflecting disk)."""
    _need("mitsuba")
    V, T, P, N, _ = _disk_case()
    f, _, _ = peers.mitsuba_form_factor(V, T[:, ::-1], P, N, samples=256)
    assert np.all(f == 0.0)
    from references import closed_forms as cf
    Vl, Tl = cf.sphere_mesh([0, 0, 0.5], 0.05, 2)
    objs = [peers.PeerObject(V, T[:, ::-1], 0.9, 0.0, "disk, front up"), peers.PeerObject(Vl, Tl, 0.0, 1.0)]
    r = peers.mitsuba_irradiance(objs, P, N, spp_direct=64, spp_indirect=1024, seed=3)
    assert np.all(r.e_indirect == 0.0) and np.all(r.e_direct > 0)
    objs[0] = peers.PeerObject(V, T, 0.9, 0.0, "disk, front down")
    r = peers.mitsuba_irradiance(objs, P, N, spp_direct=64, spp_indirect=1024, seed=3)
    assert np.all(r.e_indirect > 0)


def test_mitsuba_integrating_sphere():
    """Interreflections: a sphere lamp (radius r, black, exitance M) at the centre of a sphere of
    radius R and reflectance rho, points on the wall facing in. Every wall point sees the lamp
    with form factor f = (r/R)^2 and the wall with 1 - f; by symmetry the radiosity B is uniform,
    so H = Phi/A + rho H (1 - f): E_indirect = Phi/A (1/(1 - rho (1 - f)) - 1) (the integrating
    sphere, CIE 171:2006 test case 5.8, with the lamp's absorption). Faceting (an icosphere of 5,120
    triangles) makes the closed form about 1 % off (Mitsuba +0.9 % and references/path_tracer.py
    +0.6 % at 2,000 paths on these points, both within their standard errors of each other):
    tolerance 2.5 %, well short of the errors it is there to catch (emitters seen twice: +26 %;
    a missing factor pi, a bounce lost: > 10 %). E_direct against the exact faceted lamp."""
    _need("mitsuba")
    from references import closed_forms as cf
    R, r, rho, M = 1.0, 0.1, 0.8, 100.0
    Vw, Tw = cf.sphere_mesh([0, 0, 0], R, 4)
    Tw = Tw[:, ::-1]                                          # the wall faces the centre
    Vl, Tl = cf.sphere_mesh([0, 0, 0], r, 3)

    def area(V, T):
        c = V[T]
        return 0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1).sum()
    phi, a_wall = M * area(Vl, Tl), area(Vw, Tw)
    cen = Vw[Tw].mean(1)[::200]
    nrm = -cen / np.linalg.norm(cen, axis=1, keepdims=True)
    pts = cen + 1e-4 * nrm
    objs = [peers.PeerObject(Vw, Tw, rho, 0.0, "wall"), peers.PeerObject(Vl, Tl, 0.0, M, "lamp")]
    res = peers.mitsuba_irradiance(objs, pts, nrm, spp_direct=2048, spp_indirect=2048, seed=4)
    e_ind = phi / a_wall * (1.0 / (1.0 - rho * (1.0 - (r / R) ** 2)) - 1.0)
    assert res.e_indirect.mean() == pytest.approx(e_ind, rel=0.025)
    assert np.sqrt((res.se_indirect ** 2).sum()) / len(pts) < 0.005 * e_ind
    exact = M * peers.unoccluded_form_factor(Vl, Tl, pts, nrm)
    se = np.sqrt((res.se_direct ** 2).sum()) / len(pts)
    assert abs(res.e_direct.mean() - exact.mean()) < 4 * se
