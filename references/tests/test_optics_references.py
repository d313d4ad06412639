"""The optics closed forms (references/optics.py) against independent computations.

Every check below uses another method than the closed form: a different form of the equation, a
geometric series summed term by term, the closed forms of references/closed_forms.py, or a small
Monte Carlo ray tracer written here with analytic intersections. Monte Carlo tolerances are 5
standard errors of the estimate (computed from the samples, printed in the assertion); rounding
tolerances are stated where used.
"""
from __future__ import annotations

import numpy as np
import pytest

from references import closed_forms as cf
from references import optics as ro


def _cos_form_sp(ci, n):
    ct = np.sqrt(1 - (1 - ci ** 2) / n ** 2)
    return ((ci - n * ct) / (ci + n * ct)) ** 2, ((n * ci - ct) / (n * ci + ct)) ** 2


def test_fresnel_forms_agree():
    ci = np.cos(np.radians(np.linspace(0.0, 89.9, 300)))
    for n in (1.33, 1.5, 1.52, 2.4):
        rs, rp = ro.fresnel_sp(ci, n)
        a, b = _cos_form_sp(ci, n)
        np.testing.assert_allclose(rs, a, atol=1e-12)
        np.testing.assert_allclose(rp, b, atol=1e-12)
    assert abs(float(ro.fresnel_unpolarised(1.0, 1.5)) - 0.04) < 1e-15
    assert abs(float(ro.fresnel_unpolarised(0.0, 1.5)) - 1.0) < 1e-12


@pytest.mark.parametrize("internal", [1.0, 0.8])
def test_pane_series(internal):
    n = 1.5
    ci = np.cos(np.radians(np.linspace(0.0, 85.0, 18)))
    ct = np.sqrt(1 - (1 - ci ** 2) / n ** 2)
    t = internal ** (1 / ct)
    r_ref = t_ref = 0.0
    for r in _cos_form_sp(ci, n):
        k = np.arange(400)[:, None]
        t_ref = t_ref + 0.5 * ((1 - r) ** 2 * r ** (2 * k) * t ** (2 * k + 1)).sum(0)
        r_ref = r_ref + 0.5 * (r + ((1 - r) ** 2 * r ** (2 * k + 1) * t ** (2 * k + 2)).sum(0))
    r_p, t_p = ro.pane_rt(ci, n, internal)
    np.testing.assert_allclose(t_p, t_ref, atol=1e-12)
    np.testing.assert_allclose(r_p, r_ref, atol=1e-12)
    assert abs(float(ro.pane_rt(1.0, 1.5)[1]) - 0.96 ** 2 / (1 - 0.04 ** 2)) < 1e-15
    th = np.radians(30.0)
    assert abs(ro.disk_under_pane_intensity(th, 2.0, 0.1, 1.5) - 2.0 * np.pi * 0.01 * np.cos(th)
               * float(ro.pane_rt(np.cos(th), 1.5)[1])) < 1e-15


BIG = np.array([[5, 5, 0], [-5, 5, 0], [-5, -5, 0], [5, -5, 0.0]])
DOWN = np.array([0, 0, -1.0])


def test_clipped_disk_against_closed_forms():
    # rounding of the contour quadrature: 1e-13
    for h, a, off in ((1.0, 0.7, 0.0), (0.3, 1.0, 0.0), (1.0, 0.7, 0.3), (0.5, 0.2, 1.5)):
        f = ro.element_to_clipped_disk([off, 0, h], DOWN, [0, 0, 0], [0, 0, 1], a, BIG)
        assert abs(f - float(cf.element_to_parallel_disk_offset(h, a, off))) < 1e-13
    half = np.array([[0, 5, 0], [0, -5, 0], [5, -5, 0], [5, 5, 0.0]])
    f = ro.element_to_clipped_disk([0, 0, 1.0], DOWN, [0, 0, 0], [0, 0, 1], 0.7, half)
    assert abs(f - 0.5 * float(cf.element_to_coaxial_disk(1.0, 0.7))) < 1e-13
    sq = np.array([[0.2, 0.2, 0], [-0.2, 0.2, 0], [-0.2, -0.2, 0], [0.2, -0.2, 0.0]])
    f = ro.element_to_clipped_disk([0.1, 0.05, 1.0], DOWN, [0, 0, 0], [0, 0, 1], 0.7, sq)
    assert abs(f - float(cf.lambert_polygon(np.array([0.1, 0.05, 1.0]), DOWN, sq))) < 1e-13
    # a disk and a polygon that do not meet, and a polygon inside and outside in parts
    far = sq + np.array([3.0, 0, 0])
    assert ro.element_to_clipped_disk([0, 0, 1.0], DOWN, [0, 0, 0], [0, 0, 1], 0.7, far) == 0.0


def _cosine_dirs(n, normal, rng):
    u1, u2 = rng.random(n), rng.random(n)
    r, ph = np.sqrt(u1), 2 * np.pi * u2
    a = np.array([1.0, 0, 0]) if abs(normal[0]) < 0.9 else np.array([0, 1.0, 0])
    t1 = np.cross(normal, a)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(normal, t1)
    return (r * np.cos(ph))[:, None] * t1 + (r * np.sin(ph))[:, None] * t2 + np.sqrt(1 - u1)[:, None] * normal


def _plane_hit(o, d, p0, n):
    t = ((p0 - o) @ n) / (d @ n)
    return t, o + t[:, None] * d


@pytest.mark.parametrize("tilt, p, n_p", [
    (-0.3, [0.6, 0.1, 0.5], [-0.5, 0.0, -1.0]),  # behind the lamp's plane: the image alone, clipped by x = 0.5
    (0.3, [0.6, 0.1, 0.5], [-0.5, 0.0, -1.0]),  # in front: the lamp and its image
    (0.0, [0.1, -0.2, 0.25], [0.0, 0.0, -1.0]),  # under the lamp, the image seen whole
])
def test_disk_before_mirror_by_ray_tracing(tilt, p, n_p):
    # mirror: the square [-0.3, 0.5] x [-0.4, 0.4] in z = 0 facing up; a lamp disk of radius 0.15 at
    # height 0.4, facing down and tilted; cosine-distributed rays from the element, reflected by
    # the mirror, counted where they meet the lamp's front (and checked not to meet its back first)
    mirror = np.array([[-0.3, -0.4, 0], [0.5, -0.4, 0], [0.5, 0.4, 0], [-0.3, 0.4, 0.0]])
    c, a = np.array([0.0, 0.0, 0.4]), 0.15
    nl = np.array([tilt, 0.0, -1.0]) / np.linalg.norm([tilt, 0.0, -1.0])
    p, n_p = np.asarray(p, float), np.asarray(n_p, float) / np.linalg.norm(n_p)
    f_dir, f_mir = ro.disk_before_mirror(p, n_p, c, nl, a, mirror)
    rng = np.random.default_rng(7)
    n = 1_000_000
    d = _cosine_dirs(n, n_p, rng)
    o = np.broadcast_to(p, (n, 3))
    tl, y0 = _plane_hit(o, d, c, nl)
    at_lamp = (tl > 0) & (np.linalg.norm(y0 - c, axis=1) <= a)
    direct = at_lamp & (d @ nl < 0)
    t, x = _plane_hit(o, d, np.zeros(3), np.array([0, 0, 1.0]))
    on = (d[:, 2] < 0) & (x[:, 0] >= -0.3) & (x[:, 0] <= 0.5) & (np.abs(x[:, 1]) <= 0.4)
    assert not (on & at_lamp & (tl < t)).any()  # the lamp never hides the mirror here
    dr = d.copy()
    dr[:, 2] = -dr[:, 2]
    t2, y = _plane_hit(x, dr, c, nl)
    lit = on & (t2 > 0) & (np.linalg.norm(y - c, axis=1) <= a) & (dr @ nl < 0)
    for f, hits in ((f_dir, direct), (f_mir, lit)):
        est, se = hits.mean(), hits.std() / np.sqrt(n)
        assert abs(f - est) < 5 * se + 1e-12, (f, est, se)
    assert f_mir > 0.005


def _tube_mc(theta, phi, w, h, rho_x, rho_y, n, rng):
    """Backward rays from the opening along -d, bouncing between the walls analytically."""
    d = np.array([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
    x = rng.uniform(-w / 2, w / 2, n)
    y = rng.uniform(-w / 2, w / 2, n)
    # the unfolded end point; count the wall crossings along each axis
    xe, ye = x - h * d[0] / d[2], y - h * d[1] / d[2]
    kx = np.abs(np.floor((xe + w / 2) / w)).astype(int)
    ky = np.abs(np.floor((ye + w / 2) / w)).astype(int)
    wgt = rho_x ** kx * (1.0 if rho_y is None else rho_y ** ky)
    return wgt.mean() * w * w * d[2], wgt.std() * w * w * d[2] / np.sqrt(n)


def _tube_bounce(theta, phi, w, h, rho, n, rng):
    """The same by explicit bouncing (no unfolding): step to the next wall or the floor."""
    d = np.array([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
    p = np.stack([rng.uniform(-w / 2, w / 2, n), rng.uniform(-w / 2, w / 2, n), np.full(n, h)], 1)
    v = np.tile(-d, (n, 1))
    wgt = np.ones(n)
    alive = np.ones(n, bool)
    for _ in range(10000):
        if not alive.any():
            break
        with np.errstate(divide="ignore", invalid="ignore"):
            tx = np.where(v[:, 0] != 0, (np.sign(v[:, 0]) * w / 2 - p[:, 0]) / v[:, 0], np.inf)
            ty = np.where(v[:, 1] != 0, (np.sign(v[:, 1]) * w / 2 - p[:, 1]) / v[:, 1], np.inf)
        tz = -p[:, 2] / v[:, 2]
        t = np.minimum(np.minimum(tx, ty), tz)
        p = np.where(alive[:, None], p + t[:, None] * v, p)
        floor = alive & (t == tz)
        wallx = alive & ~floor & (t == tx)
        wally = alive & ~floor & ~wallx
        v[wallx, 0] *= -1
        v[wally, 1] *= -1
        wgt[wallx | wally] *= rho
        alive &= ~floor
    return wgt.mean() * w * w * d[2]


@pytest.mark.parametrize("theta_deg, phi_deg", [(0, 0), (20, 0), (40, 30), (70, 60), (85, 10)])
def test_mirror_tube_against_ray_tracing(theta_deg, phi_deg):
    th, ph = np.radians(theta_deg), np.radians(phi_deg)
    w, h, rx, ry = 0.1, 0.25, 0.9, 0.7
    ref = ro.mirror_channel_intensity(th, ph, w, h, rx, ry)
    est, se = _tube_mc(th, ph, w, h, rx, ry, 400_000, np.random.default_rng(1))
    assert abs(ref - est) <= 5 * se + 1e-15, (ref, est, se)
    ref1 = ro.mirror_channel_intensity(th, ph, w, h, 0.8, 0.8)
    mc = _tube_bounce(th, ph, w, h, 0.8, 20_000, np.random.default_rng(2))
    _, se1 = _tube_mc(th, ph, w, h, 0.8, 0.8, 20_000, np.random.default_rng(2))
    assert abs(ref1 - mc) <= 5 * se1 + 1e-12, (ref1, mc, se1)


@pytest.mark.slow
def test_mirror_slot_and_angle_dependence():
    th = np.radians(55.0)
    slot = ro.mirror_channel_intensity(th, 0.0, 0.1, 0.3, 0.85, length=2.0)
    # the slot in its x z plane equals the tube with y walls that are never met, times length / w
    tube = ro.mirror_channel_intensity(th, 0.0, 0.1, 0.3, 0.85, 0.0)
    assert abs(slot - tube * 2.0 / 0.1) < 1e-15
    with pytest.raises(ValueError):
        ro.mirror_channel_intensity(th, 0.3, 0.1, 0.3, 0.85, length=2.0)
    fres = lambda c: float(ro.fresnel_unpolarised(c, 1.5))
    d = np.array([np.sin(th), 0, np.cos(th)])
    assert abs(ro.mirror_channel_intensity(th, 0.0, 0.1, 0.3, fres, 1.0)
               - ro.mirror_channel_intensity(th, 0.0, 0.1, 0.3, fres(d[0]), 1.0)) < 1e-15
    # lossless walls: every ray leaves, the flux is M w^2 = pi L w^2 (quadrature to ~1e-5)
    assert abs(ro.mirror_channel_flux(0.1, 0.3, 1.0, n=120) / (np.pi * 0.01) - 1) < 1e-4
    f8 = ro.mirror_channel_flux(0.1, 0.3, 0.8, n=120) / (np.pi * 0.01)
    assert 0.4 < f8 < 0.95


def test_paraboloid_axial_by_ray_tracing():
    # smooth paraboloid r^2 = 4 f (f - z), focus at the origin, opening at z0; a sphere at the focus
    f, s, z0, zt, rho = 0.05, 0.01, -0.04, 0.045, 0.85
    r_open, r_neck = np.sqrt(4 * f * (f - z0)), np.sqrt(4 * f * (f - zt))
    ref = ro.paraboloid_axial_intensity(1.0, s, r_open, r_neck, rho)
    rng = np.random.default_rng(3)
    n = 400_000
    rr = r_open * np.sqrt(rng.random(n))
    ph = 2 * np.pi * rng.random(n)
    x, y = rr * np.cos(ph), rr * np.sin(ph)
    direct = rr < s
    z = f - rr ** 2 / (4 * f)  # where the upward ray meets the paraboloid
    on = ~direct & (z <= zt)
    p = np.stack([x, y, z], 1)
    g = np.stack([-2 * x, -2 * y, -4 * f * np.ones(n)], 1)  # gradient of r^2 + 4 f z: normal
    g /= np.linalg.norm(g, axis=1)[:, None]
    v = np.array([0, 0, 1.0]) - 2 * g[:, 2:3] * g  # reflect the upward ray
    # distance of the reflected line from the origin
    miss = np.linalg.norm(np.cross(p, v), axis=1)
    hit = on & (miss <= s)
    vals = np.where(direct, 1.0, np.where(hit, rho, 0.0))
    est = vals.mean() * np.pi * r_open ** 2
    se = vals.std() * np.pi * r_open ** 2 / np.sqrt(n)
    assert abs(est - ref) < 5 * se + 1e-12, (ref, est, se)


def _sphere_walk(tau, rho, r, R, rho_l, n, rng):
    """Photons from a lamp sphere (radius r) at the centre of a globe (radius R): isotropic
    emission from uniform points (Lambertian), analytic intersections; counts the escaped ones."""
    def unit(k):
        v = rng.normal(size=(k, 3))
        return v / np.linalg.norm(v, axis=1)[:, None]

    def cos_dir(nrm):
        k = len(nrm)
        u1, u2 = rng.random(k), rng.random(k)
        a = np.where(np.abs(nrm[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
        t1 = np.cross(nrm, a)
        t1 /= np.linalg.norm(t1, axis=1)[:, None]
        t2 = np.cross(nrm, t1)
        sr = np.sqrt(u1)
        return ((sr * np.cos(2 * np.pi * u2))[:, None] * t1 + (sr * np.sin(2 * np.pi * u2))[:, None] * t2
                + np.sqrt(1 - u1)[:, None] * nrm)

    nrm = unit(n)
    p = r * nrm
    v = cos_dir(nrm)
    escaped = 0
    alive = np.arange(n)
    for _ in range(400):
        if len(alive) == 0:
            break
        # to the globe: |p + t v| = R
        b = (p * v).sum(1)
        t = -b + np.sqrt(b * b - ((p * p).sum(1) - R * R))
        q = p + t[:, None] * v
        u = rng.random(len(alive))
        escaped += int((u < tau).sum())
        refl = (u >= tau) & (u < tau + rho)
        q, alive = q[refl], alive[refl]
        v = cos_dir(-q / R)
        # does the reflected ray meet the lamp sphere?
        b = (q * v).sum(1)
        c = (q * q).sum(1) - r * r
        disc = b * b - c
        meet = (disc > 0) & (-b - np.sqrt(np.maximum(disc, 0)) > 0)
        keep_lamp = meet & (rng.random(len(alive)) < rho_l)
        tl = -b - np.sqrt(np.maximum(disc, 0))
        ql = q + tl[:, None] * v
        nl = ql / r
        vl = cos_dir(nl)
        p = np.where(meet[:, None], ql, q)
        v = np.where(meet[:, None], vl, v)
        live = ~meet | keep_lamp
        p, v, alive = p[live], v[live], alive[live]
    return escaped / n, np.sqrt(escaped / n * (1 - escaped / n) / n)


@pytest.mark.parametrize("r, rho_l", [(0.0, 0.0), (0.3, 0.0), (0.5, 0.0), (0.5, 0.6)])
def test_covered_sphere_by_photons(r, rho_l):
    tau, rho, R = 0.5, 0.45, 1.0
    ref = ro.covered_sphere_efficiency(tau, rho, r, R, rho_l)
    if r == 0.0:
        assert abs(ref - tau / (1 - rho)) < 1e-15
        r = 1e-9
    est, se = _sphere_walk(tau, rho, r, R, rho_l, 200_000, np.random.default_rng(11))
    assert abs(est - ref) < 5 * se, (ref, est, se)
