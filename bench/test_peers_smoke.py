"""Calibration smoke test for the peer solvers (bench/peers.py). Manual, not part of the suite.

Run it explicitly (about 30 s on 2 cores):

    .venv/bin/python -m pytest bench/test_peers_smoke.py -q

It is skipped unless this file is named on the command line or HEMILUX_PEER_SMOKE=1 is set, so a
bare ``pytest`` from the repository root (which would otherwise recurse into bench/) does not run
it; each peer is skipped when bpy or pyradiance is not installed.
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
