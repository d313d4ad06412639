"""An independent reference for luminaire optics (issue 21): Mitsuba 3 (`pip install mitsuba==3.9.1`,
variant llvm_ad_rgb; it needs libLLVM >= 16: DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM-19.so
from Debian's libllvm19, set by default below).

    python bench/optics_mitsuba.py check       the harness against the closed forms of references/optics.py
    python bench/optics_mitsuba.py reference   reference tables of the two bundled luminaires -> bench/data/optics_*.json
    python bench/optics_mitsuba.py compare     hemilux's solves/optics.py against those tables, timed
    python bench/optics_mitsuba.py raycast     rays/s of solver/formfactors/raycast.py on the downlight
Run the long ones with `nice -n 15`; the machine is shared.

What Mitsuba computes (its own ray tracing, BSDF sampling and path integrator, `path`, with
next-event estimation and multiple importance sampling):
- the far-field intensity I(d) = pi R^2 x the mean radiance of rays parallel to -d through a disk of
  radius R (the luminaire's bounding sphere) perpendicular to d: a disk that covers the luminaire
  collects all its light toward d, and each ray's radiance is an unbiased estimate of the mean.
  Chosen over photon binning because it estimates I at the table's own directions (binning
  estimates a bin's mean, biased where I is curved within a bin: at the beam's shoulder), and each
  direction gets its own independent standard error (the sample standard deviation / sqrt(N));
- the flux out: directions uniform on the sphere and points uniform on the disk, Phi = 4 pi x
  pi R^2 x mean radiance (the sphere integral of I by Monte Carlo), with its standard error;
- the bare lamp's flux out the same way on the lamp alone, and LOR = Phi / Phi_bare (standard
  error by the delta method: the two runs are independent).

Materials (the issue 21 keys, both sides): the default is `hemilux`, a Python BSDF written here
from the definitions (docs/optics.md): Lambertian reflection and transmission, a perfect mirror
or the Gaussian lobe of standard deviation spread_deg about the mirror direction (the exponential
map of an isotropic Gaussian, folded at the horizon, BSDF rho_s g(w_o; R w_i) / cos(theta_o)),
straight-through transmission, and with `ior` the pane's Fresnel R and T per polarisation. It
shares no code with the solver. `--bsdf builtin` uses Mitsuba's own plugins where they exist:
`conductor` (material "none", i.e. reflectance 1, scaled by specular_reflectance) for a mirror,
`blendbsdf` of `diffuse` and the mirror for diffuse + specular, `roughconductor` (Beckmann) for a
spread (roughness alpha = sigma / sqrt(2): the Beckmann slopes have a standard deviation alpha /
sqrt(2) per axis and the reflected ray turns by twice the facet's tilt, so at normal incidence
the lobe's sigma is sqrt(2) alpha; at oblique incidence it narrows across the plane of incidence
by cos(theta), unlike the issue's isotropic lobe, and shadowing-masking loses a little energy), and
`thindielectric` (Fresnel averaged over polarisations before the pane's series, the hemilux
definition after: 1.4 % apart in T at 60 degrees for n = 1.5). Mitsuba 3 has no diffuse transmitter,
so an opal side is the Python BSDF in both modes. Emitters: an `area` emitter of radiance M / pi on
the lamp mesh (front side), a black BSDF.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-19.so")
HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

import drjit as dr  # noqa: E402
import mitsuba as mi  # noqa: E402

mi.set_variant("llvm_ad_rgb")

KEYS = ("reflectance", "specular", "spread_deg", "transmittance", "transmittance_regular", "ior")


# ---------------------------------------------------------------------------------------------
# the hemilux material as a Mitsuba BSDF (local frame: z is the geometric normal, wi toward the
# camera side, wo the sampled direction toward the light)


def _pane(cos_t, n):
    """Per-polarisation Fresnel of a lossless pane, averaged: (R, T) (Born & Wolf 1.5.2; the series
    of internal reflections, Siegel & Howell 17.3)."""
    ci = dr.clip(cos_t, 0.0, 1.0)
    ct = dr.safe_sqrt(1.0 - (1.0 - ci * ci) / (n * n))
    rs = dr.square((ci - n * ct) / (ci + n * ct))
    rp = dr.square((n * ci - ct) / (n * ci + ct))
    t = 0.5 * ((1.0 - rs) / (1.0 + rs) + (1.0 - rp) / (1.0 + rp))
    return 1.0 - t, t


class HemiluxSide(mi.BSDF):
    """Both sides of an issue 21 material: props f_<key> and b_<key> (front, back)."""

    def __init__(self, props):
        mi.BSDF.__init__(self, props)
        get = lambda k, d=0.0: float(props[k]) if k in props.keys() else d
        self.p = {s: {k: get(f"{s}_{k}") for k in KEYS} for s in ("f", "b")}
        flags = mi.BSDFFlags.FrontSide | mi.BSDFFlags.BackSide
        for s in self.p.values():
            if s["reflectance"] > 0:
                flags |= mi.BSDFFlags.DiffuseReflection
            if s["transmittance"] > 0:
                flags |= mi.BSDFFlags.DiffuseTransmission
            if s["specular"] > 0 or s["ior"] > 0:
                flags |= mi.BSDFFlags.GlossyReflection if s["spread_deg"] > 0 else mi.BSDFFlags.DeltaReflection
            if s["transmittance_regular"] > 0 or s["ior"] > 0:
                flags |= mi.BSDFFlags.DeltaTransmission
        self.m_flags = flags
        self.m_components = [flags]

    def _side(self, front):
        """Per-lane material values (rd, td, rs, sigma, tr, ior) selected by the side."""
        f, b = self.p["f"], self.p["b"]
        sel = lambda k: dr.select(front, mi.Float(f[k]), mi.Float(b[k]))
        return (sel("reflectance"), sel("transmittance"), sel("specular"), sel("spread_deg") * (dr.pi / 180.0),
                sel("transmittance_regular"), sel("ior"))

    def _rs_tr(self, cos_t, rs, tr, ior):
        fr, ft = _pane(cos_t, dr.maximum(ior, 1.0))
        glass = ior > 0
        return dr.select(glass, fr, rs), dr.select(glass, ft, tr)

    @staticmethod
    def _lobe_pdf(w, m, sigma):
        a = dr.acos(dr.clip(dr.dot(w, m), -1.0, 1.0))
        ratio = dr.select(a < 1e-7, 1.0, a / dr.maximum(dr.sin(a), 1e-30))
        return dr.exp(-a * a / (2.0 * sigma * sigma)) / (2.0 * dr.pi * sigma * sigma) * ratio

    def _folded_pdf(self, w, m, sigma):
        wf = mi.Vector3f(w.x, w.y, -w.z)
        return self._lobe_pdf(w, m, sigma) + self._lobe_pdf(wf, m, sigma)

    def _weights(self, wi, front):
        rd, td, rs, sigma, tr, ior = self._side(front)
        c = dr.abs(wi.z)
        rs_c, tr_c = self._rs_tr(c, rs, tr, ior)
        tot = rd + td + rs_c + tr_c
        inv = dr.select(tot > 0, 1.0 / tot, 0.0)
        return (rd * inv, td * inv, rs_c * inv, tr_c * inv), (rd, td, rs, sigma, tr, ior)

    def sample(self, ctx, si, s1, s2, active=True):
        wi = si.wi
        front = wi.z > 0
        sgn = dr.select(front, 1.0, -1.0)
        (pd, pt, ps, pr), (rd, td, rs, sigma, tr, ior) = self._weights(wi, front)
        cos_h = mi.warp.square_to_cosine_hemisphere(s2)
        m = mi.Vector3f(-wi.x, -wi.y, wi.z)
        fr = mi.Frame3f(m)
        alpha = sigma * dr.sqrt(-2.0 * dr.log(dr.maximum(1.0 - s2.x, 1e-30)))
        phi = 2.0 * dr.pi * s2.y
        lob = fr.to_world(mi.Vector3f(dr.sin(alpha) * dr.cos(phi), dr.sin(alpha) * dr.sin(phi), dr.cos(alpha)))
        lob = mi.Vector3f(lob.x, lob.y, dr.select(lob.z * sgn < 0, -lob.z, lob.z))
        c_d, c_t, c_s = s1 < pd, (s1 >= pd) & (s1 < pd + pt), (s1 >= pd + pt) & (s1 < pd + pt + ps)
        c_r = s1 >= pd + pt + ps
        glossy = sigma > 0
        wo = dr.select(c_d, mi.Vector3f(cos_h.x, cos_h.y, cos_h.z * sgn),
                       dr.select(c_t, mi.Vector3f(cos_h.x, cos_h.y, -cos_h.z * sgn),
                                 dr.select(c_s, dr.select(glossy, lob, m), -wi)))
        bs = mi.BSDFSample3f()
        bs.wo = wo
        bs.eta = 1.0
        bs.sampled_component = mi.UInt32(0)
        delta = (c_s & ~glossy) | c_r
        value, pdf = self._eval_pdf(wi, wo, front)
        rs_c, tr_c = self._rs_tr(dr.abs(wi.z), rs, tr, ior)
        bs.pdf = dr.select(c_s & ~glossy, ps, dr.select(c_r, pr, pdf))
        weight = dr.select(c_s & ~glossy, rs_c / dr.maximum(ps, 1e-30),
                           dr.select(c_r, tr_c / dr.maximum(pr, 1e-30), value / dr.maximum(pdf, 1e-30)))
        bs.sampled_type = dr.select(c_s & ~glossy, mi.UInt32(+mi.BSDFFlags.DeltaReflection),
                                    dr.select(c_r, mi.UInt32(+mi.BSDFFlags.DeltaTransmission),
                                              dr.select(c_s, mi.UInt32(+mi.BSDFFlags.GlossyReflection),
                                                        dr.select(c_t, mi.UInt32(+mi.BSDFFlags.DiffuseTransmission),
                                                                  mi.UInt32(+mi.BSDFFlags.DiffuseReflection)))))
        ok = active & (pd + pt + ps + pr > 0) & (dr.abs(wi.z) > 0) & (delta | (pdf > 0))
        return bs, dr.select(ok, mi.Color3f(weight), mi.Color3f(0.0))

    def _eval_pdf(self, wi, wo, front):
        """The non-delta parts: value (f cos(theta_o)) and the sampling density."""
        (pd, pt, ps, _), (rd, td, rs, sigma, tr, ior) = self._weights(wi, front)
        same = wi.z * wo.z > 0
        co = dr.abs(wo.z)
        val = dr.select(same, rd, td) * co / dr.pi
        pdf = dr.select(same, pd, pt) * co / dr.pi
        glossy = (sigma > 0) & same
        m = mi.Vector3f(-wo.x, -wo.y, wo.z)
        g = self._folded_pdf(wi, m, dr.maximum(sigma, 1e-6))
        rs_o, _ = self._rs_tr(co, rs, tr, ior)
        val += dr.select(glossy, rs_o * g * co / dr.maximum(dr.abs(wi.z), 1e-30), 0.0)
        mw = mi.Vector3f(-wi.x, -wi.y, wi.z)
        pdf += dr.select(glossy, ps * self._folded_pdf(wo, mw, dr.maximum(sigma, 1e-6)), 0.0)
        return val, pdf

    def eval(self, ctx, si, wo, active=True):
        return mi.Color3f(self._eval_pdf(si.wi, wo, si.wi.z > 0)[0])

    def pdf(self, ctx, si, wo, active=True):
        return self._eval_pdf(si.wi, wo, si.wi.z > 0)[1]

    def eval_pdf(self, ctx, si, wo, active=True):
        v, p = self._eval_pdf(si.wi, wo, si.wi.z > 0)
        return mi.Color3f(v), p

    def traverse(self, callback):
        pass

    def to_string(self):
        return f"HemiluxSide[{self.p}]"


mi.register_bsdf("hemilux_side", lambda props: HemiluxSide(props))


# ---------------------------------------------------------------------------------------------
# scenes


def _side_keys(keys: dict, back: dict | None) -> dict:
    """Front and back key values (the issue 21 rule: the back is black unless the object transmits,
    then the same as the front; a `back` table gives its reflection keys)."""
    front = {k: float(keys.get(k, 0.0)) for k in KEYS}
    transmits = front["transmittance"] > 0 or front["transmittance_regular"] > 0 or front["ior"] > 0
    if back is None:
        b = dict(front) if transmits else {k: 0.0 for k in KEYS}
    else:
        b = {k: (front[k] if k in ("transmittance", "transmittance_regular", "ior") else float(back.get(k, 0.0)))
             for k in KEYS}
    return {**{f"f_{k}": v for k, v in front.items()}, **{f"b_{k}": v for k, v in b.items()}}


def _bsdf(keys: dict, back: dict | None, mode: str) -> dict:
    """A Mitsuba BSDF dict for an object's keys."""
    sides = _side_keys(keys, back)
    black = {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.0}}
    f = {k[2:]: v for k, v in sides.items() if k.startswith("f_")}
    b = {k[2:]: v for k, v in sides.items() if k.startswith("b_")}
    plain_back = all(v == 0 for v in b.values())
    if mode == "builtin" and plain_back and f["transmittance"] == 0 and f["ior"] == 0 \
            and f["transmittance_regular"] == 0:
        rd, rs, sig = f["reflectance"], f["specular"], math.radians(f["spread_deg"])
        if rs == 0:
            return {"type": "diffuse", "reflectance": {"type": "rgb", "value": rd}}
        spec = ({"type": "conductor", "material": "none"} if sig == 0 else
                {"type": "roughconductor", "material": "none", "distribution": "beckmann",
                 "alpha": sig / math.sqrt(2.0)})
        if rd == 0:
            spec["specular_reflectance"] = {"type": "rgb", "value": rs}
            return spec
        w = 1.0 - rd  # (1 - w) x diffuse(1) + w x mirror(rs / w)
        spec["specular_reflectance"] = {"type": "rgb", "value": rs / w}
        return {"type": "blendbsdf", "weight": w,
                "a": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 1.0}}, "b": spec}
    if mode == "builtin" and f["ior"] > 0 and f["reflectance"] == 0 and f["transmittance"] == 0:
        return {"type": "thindielectric", "int_ior": f["ior"], "ext_ior": 1.0}
    if all(v == 0 for v in sides.values()):
        return black
    return {"type": "hemilux_side", **sides}


def _write_obj(path, v, f):
    with open(path, "w") as fh:
        fh.write("".join(f"v {a:.17g} {b:.17g} {c:.17g}\n" for a, b, c in v))
        fh.write("".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in f))


def mitsuba_scene(parts, mode: str = "hemilux", max_depth: int = 128):
    """parts: list of dicts name, vertices (V, 3), triangles (T, 3), keys (issue 21 keys), back
    (or None), radiance (L = M / pi of an emitter's front, 0 otherwise)."""
    tmp = tempfile.mkdtemp(prefix="optics_mi_")
    d = {"type": "scene", "integrator": {"type": "path", "max_depth": max_depth, "rr_depth": max_depth,
                                         "hide_emitters": False}}
    for i, p in enumerate(parts):
        path = os.path.join(tmp, f"{i}.obj")
        _write_obj(path, p["vertices"], p["triangles"])
        shape = {"type": "obj", "filename": path, "face_normals": True, "bsdf": _bsdf(p["keys"], p.get("back"), mode)}
        if p.get("radiance", 0.0) > 0:
            shape["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": float(p["radiance"])}}
        d[f"shape_{i}"] = shape
    return mi.load_dict(d)


def parts_from_toml(path, segments: int | None = None) -> list:
    """The parts of a bundled scene file (meshes read as OBJ, the reflector rebuilt with `segments`
    facets around when given)."""
    path = Path(path)
    doc = tomllib.loads(path.read_text())
    out = []
    for o in doc["object"]:
        v, f = _read_obj(path.parent / o["mesh"])
        if segments is not None and o["name"] == "Reflector":
            from blend_scenes.make_optics_scenes import downlight_reflector
            m = downlight_reflector(segments)
            v, f = m.vertices, m.triangles
        c = v[f]
        area = 0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1).sum()
        flux = o.get("flux_lm", o.get("flux_w"))
        rad = float(flux) / area / math.pi if flux else 0.0
        out.append({"name": o["name"], "vertices": v, "triangles": f, "keys": o, "back": o.get("back"),
                    "radiance": rad})
    return out


def _read_obj(path):
    v, f = [], []
    for line in open(path):
        s = line.split()
        if s and s[0] == "v":
            v.append([float(x) for x in s[1:4]])
        elif s and s[0] == "f":
            ix = [int(x.split("/")[0]) - 1 for x in s[1:]]
            f += [[ix[0], ix[k], ix[k + 1]] for k in range(1, len(ix) - 1)]
    return np.array(v), np.array(f, dtype=np.int64)


# ---------------------------------------------------------------------------------------------
# estimators


def _bound(parts):
    pts = np.concatenate([p["vertices"] for p in parts])
    c = 0.5 * (pts.min(0) + pts.max(0))
    return c, float(np.sqrt(((pts - c) ** 2).sum(1)).max()) * 1.001


def _frame(d):
    a = np.where(np.abs(d[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    u = np.cross(d, a)
    u /= np.linalg.norm(u, axis=1)[:, None]
    return u, np.cross(d, u)


def _radiance(scene, o, d, seed):
    n = len(o)
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(seed, n)
    ray = mi.Ray3f(mi.Point3f(*[mi.Float(o[:, k]) for k in range(3)]),
                   mi.Vector3f(*[mi.Float(d[:, k]) for k in range(3)]))
    spec, _, _ = scene.integrator().sample(scene, sampler, ray)
    return np.array(spec[0], dtype=np.float64)


def _disk_rays(dirs, centre, radius, rng, reach=None):
    """Rays along -d from a disk of `radius` perpendicular to d, `reach` (default 2 radius) from the
    centre: beyond everything in the scene, so each ray meets the whole luminaire."""
    u, v = _frame(dirs)
    r = radius * np.sqrt(rng.random(len(dirs)))
    ph = 2 * np.pi * rng.random(len(dirs))
    far = 2.0 * radius if reach is None else reach
    o = centre + (r * np.cos(ph))[:, None] * u + (r * np.sin(ph))[:, None] * v + far * dirs
    return o, -dirs


def far_field(scene, dirs, centre, radius, n_per, seed=1, chunk=1 << 21, reach=None):
    """I(d) = pi R^2 x mean radiance over the disk, and its standard error, per direction (D, 3)."""
    rng = np.random.default_rng(seed)
    s1 = np.zeros(len(dirs))
    s2 = np.zeros(len(dirs))
    per = max(1, chunk // len(dirs))
    done, k = 0, 0
    while done < n_per:
        m = min(per, n_per - done)
        idx = np.repeat(np.arange(len(dirs)), m)
        o, d = _disk_rays(dirs[idx], centre, radius, rng, reach)
        L = _radiance(scene, o, d, seed * 100003 + k)
        s1 += np.bincount(idx, weights=L, minlength=len(dirs))
        s2 += np.bincount(idx, weights=L * L, minlength=len(dirs))
        done += m
        k += 1
    mean = s1 / n_per
    var = np.maximum(s2 / n_per - mean ** 2, 0.0)
    area = np.pi * radius ** 2
    return area * mean, area * np.sqrt(var / (n_per - 1))


def flux_out(scene, centre, radius, n, seed=2, chunk=1 << 21):
    """Phi = 4 pi x pi R^2 x mean radiance over uniform directions and disk points; standard error."""
    rng = np.random.default_rng(seed)
    s1 = s2 = 0.0
    done, k = 0, 0
    while done < n:
        m = min(chunk, n - done)
        z = 2 * rng.random(m) - 1
        ph = 2 * np.pi * rng.random(m)
        s = np.sqrt(1 - z * z)
        dirs = np.stack([s * np.cos(ph), s * np.sin(ph), z], 1)
        o, d = _disk_rays(dirs, centre, radius, rng)
        L = _radiance(scene, o, d, seed * 100003 + k)
        s1 += L.sum()
        s2 += (L * L).sum()
        done += m
        k += 1
    mean = s1 / n
    var = max(s2 / n - mean ** 2, 0.0)
    f = 4 * np.pi * np.pi * radius ** 2
    return f * mean, f * math.sqrt(var / (n - 1))


def type_c(c_deg, g_deg):
    """Type C directions (docs/photometry.md: gamma 0 = nadir -z, C 0 = +x, C 90 = +y)."""
    c, g = np.radians(c_deg), np.radians(g_deg)
    return np.stack(np.broadcast_arrays(np.sin(g) * np.cos(c), np.sin(g) * np.sin(c), -np.cos(g)), -1)


# ---------------------------------------------------------------------------------------------
# the closed-form cases (shared with tests/test_optics.py through `case_parts`)


def _quad(a, b, c, d):
    return np.array([a, b, c, d], float), np.array([[0, 1, 2], [0, 2, 3]])


def _part(name, vf, keys=None, radiance=0.0):
    v, f = vf
    return {"name": name, "vertices": v, "triangles": f, "keys": keys or {}, "back": None, "radiance": radiance}


def tube_parts(w=0.1, h=0.25, rho=0.8, two_walls=False, length=None):
    """A Lambertian floor (L = 1) at z = 0 between mirror walls at x = +-w/2 (and y = +-w/2 unless
    two_walls; then the slot is `length` long in y), height h, open at the top; walls face inward."""
    y = w / 2 if length is None else length / 2
    x = w / 2
    parts = [_part("floor", _quad([-x, -y, 0], [x, -y, 0], [x, y, 0], [-x, y, 0]), radiance=1.0)]
    walls = [_quad([-x, -y, 0], [-x, y, 0], [-x, y, h], [-x, -y, h]),  # x = -w/2, normal +x
             _quad([x, -y, 0], [x, -y, h], [x, y, h], [x, y, 0])]  # x = +w/2, normal -x
    if not two_walls:
        walls += [_quad([-x, -y, 0], [-x, -y, h], [x, -y, h], [x, -y, 0]),  # y = -w/2, normal +y
                  _quad([-x, y, 0], [x, y, 0], [x, y, h], [-x, y, h])]
    for i, vf in enumerate(walls):
        parts.append(_part(f"wall{i}", vf, {"specular": rho}))
    return parts


def _icosphere(r, level, centre=(0, 0, 0)):
    from references.closed_forms import sphere_mesh
    v, t = sphere_mesh(np.asarray(centre, float), r, subdivisions=level)
    return v, t


def covered_sphere_parts(r=0.02, big=0.06, tau=0.5, rho=0.45, level=4):
    lamp_v, lamp_t = _icosphere(r, level)
    g_v, g_t = _icosphere(big, level)
    return [_part("lamp", (lamp_v, lamp_t), radiance=1.0),
            _part("globe", (g_v, g_t), {"transmittance": tau, "reflectance": rho})]


def _disk(radius, z, n=128, up=True):
    th = 2 * np.pi * np.arange(n) / n
    v = np.concatenate([[[0, 0, z]], np.stack([radius * np.cos(th), radius * np.sin(th), np.full(n, z)], 1)])
    j = np.arange(n)
    f = np.stack([np.zeros(n, int), 1 + j, 1 + (j + 1) % n], 1)
    return v, (f if up else f[:, ::-1])


def pane_parts(a=0.05, h=0.1, half=1.0, ior=1.5):
    return [_part("lamp", _disk(a, 0.0), radiance=1.0),
            _part("pane", _quad([-half, -half, h], [half, -half, h], [half, half, h], [-half, half, h]), {"ior": ior})]


def paraboloid_parts(f=0.05, s=0.008, z_open=-0.04, z_top=0.045, rho=0.85, segments=192):
    from blend_scenes.make_optics_scenes import paraboloid
    m = paraboloid(z_top, z_open, f, segments)
    lv, lt = _icosphere(s, 4)
    return [_part("lamp", (lv, lt), radiance=1.0), _part("reflector", (m.vertices, m.triangles), {"specular": rho})]


def check(args):
    """The harness against references/optics.py."""
    from references import optics as ro
    out = {}
    n = args.rays
    for mode in ("hemilux", "builtin"):
        parts = tube_parts()
        sc = mitsuba_scene(parts, mode)
        c, R = _bound(parts)
        th = np.radians([0.0, 20.0, 40.0, 70.0])
        ph = np.radians([0.0, 0.0, 30.0, 60.0])
        dirs = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], 1)
        t0 = time.perf_counter()
        I, se = far_field(sc, dirs, c, R, n)
        ref = np.array([ro.mirror_channel_intensity(a, b, 0.1, 0.25, 0.8, 0.8) for a, b in zip(th, ph)])
        out[f"tube_{mode}"] = {"I": I.tolist(), "se": se.tolist(), "closed_form": ref.tolist(),
                               "z": ((I - ref) / se).tolist(), "seconds": time.perf_counter() - t0}
        print(f"mirror tube ({mode}): z = {np.round((I - ref) / se, 2)}  rel = {np.round(I / ref - 1, 5)}")
    parts = covered_sphere_parts()
    sc = mitsuba_scene(parts)
    c, R = _bound(parts)
    phi, se = flux_out(sc, c, R, 4 * n)
    la = _area(parts[0])
    ga = _area(parts[1])
    ref = ro.covered_sphere_efficiency(0.5, 0.45, math.sqrt(la), math.sqrt(ga)) * math.pi * la
    out["covered_sphere"] = {"flux": phi, "se": se, "closed_form": ref, "z": (phi - ref) / se}
    print(f"covered sphere: flux {phi:.6g} +- {se:.2g}, closed form {ref:.6g}, z = {(phi - ref) / se:.2f}")
    for mode in ("hemilux", "builtin"):
        parts = pane_parts()
        sc = mitsuba_scene(parts, mode)
        th = np.radians([0.0, 30.0, 60.0])
        dirs = np.stack([np.sin(th), 0 * th, np.cos(th)], 1)
        c, R = np.zeros(3), 0.06
        I, se = far_field(sc, dirs, c, R, n, reach=3.0)  # from beyond the 2 m pane
        ref = np.array([ro.disk_under_pane_intensity(t, 1.0, 0.05, 1.5) for t in th])
        lamp_area = _area(parts[0])
        ref *= lamp_area / (np.pi * 0.05 ** 2)  # the 128-gon's area
        out[f"pane_{mode}"] = {"I": I.tolist(), "se": se.tolist(), "closed_form": ref.tolist()}
        print(f"pane ({mode}): z = {np.round((I - ref) / se, 2)}  rel = {np.round(I / ref - 1, 5)}")
    parts = paraboloid_parts()
    sc = mitsuba_scene(parts)
    c, R = _bound(parts)
    I, se = far_field(sc, np.array([[0.0, 0.0, -1.0]]), c, R, 4 * n)
    r_open = math.sqrt(4 * 0.05 * (0.05 + 0.04))
    r_neck = math.sqrt(4 * 0.05 * (0.05 - 0.045))
    ref = ro.paraboloid_axial_intensity(1.0, 0.008, r_open, r_neck, 0.85)
    out["paraboloid"] = {"I": float(I[0]), "se": float(se[0]), "closed_form": ref}
    print(f"paraboloid (192 facets around): I(0) {I[0]:.6g} +- {se[0]:.2g}, smooth closed form {ref:.6g} "
          f"({I[0] / ref - 1:+.4f})")
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=1))


def _area(p):
    c = p["vertices"][p["triangles"]]
    return float(0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1).sum())


EXAMPLES = {"downlight": ROOT / "blend_scenes/downlight/downlight.toml",
            "covered_lamp": ROOT / "blend_scenes/covered_lamp/covered_lamp.toml"}
C_STEP, GAMMA_STEP = 15.0, 2.5  # the compared table: 24 C planes x 73 gamma values


def table_directions(c_step=C_STEP, gamma_step=GAMMA_STEP):
    c = np.arange(int(round(360 / c_step))) * c_step
    g = np.arange(int(round(180 / gamma_step)) + 1) * gamma_step
    cc, gg = np.meshgrid(c, g, indexing="ij")
    return c, g, type_c(cc.ravel(), gg.ravel())


def reference(args):
    """Reference tables of the bundled luminaires: bench/data/optics_<name>.json."""
    for name in args.names:
        parts = parts_from_toml(EXAMPLES[name])
        lamp = [p for p in parts if p["radiance"] > 0]
        c, R = _bound(parts)
        c_deg, g_deg, dirs = table_directions()
        t0 = time.perf_counter()
        sc = mitsuba_scene(parts, args.bsdf)
        I, se = far_field(sc, dirs, c, R, args.rays, seed=11)
        t1 = time.perf_counter()
        phi, phi_se = flux_out(sc, c, R, args.flux_rays, seed=12)
        t2 = time.perf_counter()
        bare, bare_se = flux_out(mitsuba_scene(lamp, args.bsdf), c, R, args.flux_rays, seed=13)
        t3 = time.perf_counter()
        lor = phi / bare
        lor_se = lor * math.sqrt((phi_se / phi) ** 2 + (bare_se / bare) ** 2)
        emitted = sum(p["radiance"] * math.pi * _area(p) for p in lamp)
        out = {"name": name, "scene": str(EXAMPLES[name].relative_to(ROOT)),
               "command": "nice -n 15 python bench/optics_mitsuba.py reference " + " ".join(sys.argv[2:]),
               "mitsuba": mi.__version__, "variant": mi.variant(), "bsdf": args.bsdf,
               "rays_per_direction": args.rays, "flux_rays": args.flux_rays,
               "c_deg": c_deg.tolist(), "gamma_deg": g_deg.tolist(),
               "intensity_cd": I.reshape(len(c_deg), len(g_deg)).tolist(),
               "intensity_se": se.reshape(len(c_deg), len(g_deg)).tolist(),
               "flux_emitted_lm": emitted, "flux_out_lm": phi, "flux_out_se": phi_se,
               "bare_flux_out_lm": bare, "bare_flux_out_se": bare_se, "lor": lor, "lor_se": lor_se,
               "max_intensity_cd": float(I.max()), "se_rms_over_imax": float(np.sqrt((se ** 2).mean()) / I.max()),
               "seconds": {"table": t1 - t0, "flux": t2 - t1, "bare": t3 - t2},
               "when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
               "load_average": os.getloadavg()[0]}
        path = HERE / "data" / f"optics_{name}{args.suffix}.json"
        path.write_text(json.dumps(out, indent=1))
        print(f"{name}: I_max {I.max():.2f} cd, table SE RMS {out['se_rms_over_imax']:.4%} of I_max; flux out "
              f"{phi:.2f} +- {phi_se:.2f} lm, bare {bare:.2f} +- {bare_se:.2f}, LOR {lor:.4f} +- {lor_se:.4f}; "
              f"{t3 - t0:.0f} s -> {path.relative_to(ROOT)}")


def _hemilux(name, segments=None, **kw):
    from solver.solves import optics as op
    lum = op.read_luminaire(EXAMPLES[name])
    if segments is not None:
        from blend_scenes.make_optics_scenes import downlight_reflector
        lum = op.Luminaire(tuple(op.Part(p.name, downlight_reflector(segments), p.material, p.exitance)
                                 if p.name == "Reflector" else p for p in lum.parts), lum.flux_unit)
    t0, c0 = time.perf_counter(), time.process_time()
    res = op.compute_optics(lum, c_step_deg=C_STEP, gamma_step_deg=GAMMA_STEP, **kw)
    return res, time.perf_counter() - t0, time.process_time() - c0


def compare(args):
    """hemilux against the reference tables: RMS of the table difference over the reference's
    I_max, LOR, times; Mitsuba's time at hemilux's error from its 1 / sqrt(N) scaling."""
    rows = {}
    for name in args.names:
        ref = json.loads((HERE / "data" / f"optics_{name}.json").read_text())
        iref = np.array(ref["intensity_cd"])
        se = np.array(ref["intensity_se"])
        kw = dict(resolution=args.resolution, lamp_rays_n=args.lamp_rays, unit_rays_n=args.unit_rays,
                  replicates=args.replicates, tolerance=args.tolerance, workers=args.workers)
        res, wall, cpu = _hemilux(name, **kw)
        imax = float(iref.max())
        rms = float(np.sqrt(((res.intensity - iref) ** 2).mean()) / imax)
        ref_rms = float(np.sqrt((se ** 2).mean()) / imax)
        lor_dev = res.lor / ref["lor"] - 1
        # Mitsuba side by side at hemilux's estimated table error: its SE RMS falls as 1 / sqrt(rays)
        # (run with at most args.mitsuba_rays per direction; beyond, the time is scaled by the count)
        n_eq = max(16, int(math.ceil(ref["rays_per_direction"] * (ref_rms / max(res.rms_error, 1e-12)) ** 2)))
        n_run = min(n_eq, args.mitsuba_rays)
        parts = parts_from_toml(EXAMPLES[name])
        c, R = _bound(parts)
        w0, c0 = time.perf_counter(), time.process_time()
        sc = mitsuba_scene(parts)
        im, ise = far_field(sc, table_directions()[2], c, R, n_run, seed=21)
        mi_wall, mi_cpu = (time.perf_counter() - w0) * n_eq / n_run, (time.process_time() - c0) * n_eq / n_run
        ise = ise * math.sqrt(n_run / n_eq)
        mi_rms = float(np.sqrt((ise ** 2).mean()) / imax)
        mi_vs_ref = float(np.sqrt(((im.reshape(iref.shape) - iref) ** 2).mean()) / imax)
        # LOR: Mitsuba's flux rays scale as (its SE / hemilux's)^2 from the reference run
        mi_lor_at = (ref["seconds"]["flux"] + ref["seconds"]["bare"]) * (ref["lor_se"] / max(res.lor_se, 1e-12)) ** 2
        rows[name] = {"settings": res.settings, "hemilux_seconds_wall": wall, "hemilux_seconds_cpu": cpu,
                      "hemilux_seconds": res.seconds, "rays": res.rays,
                      "rms_vs_reference": rms, "reference_se_rms": ref_rms,
                      "rms_estimated": res.rms_error, "imax_hemilux": res.max_intensity, "imax_reference": imax,
                      "lor_hemilux": res.lor, "lor_hemilux_se": res.lor_se, "lor_reference": ref["lor"],
                      "lor_reference_se": ref["lor_se"], "lor_deviation": lor_dev,
                      "efficiency_hemilux": res.flux_out / res.flux_emitted,
                      "flux_out_table_vs_balance": res.flux_out_table / res.flux_out - 1,
                      "mitsuba_rays_per_direction_at_hemilux_error": n_eq, "mitsuba_rays_per_direction_run": n_run,
                      "mitsuba_seconds_wall": mi_wall,
                      "mitsuba_seconds_cpu": mi_cpu, "mitsuba_se_rms": mi_rms, "mitsuba_rms_vs_reference": mi_vs_ref,
                      "mitsuba_flux_seconds_at_hemilux_lor_se_extrapolated": mi_lor_at,
                      "load_average": os.getloadavg()[0]}
        print(f"{name}: table RMS {rms:.3%} of I_max (reference SE {ref_rms:.3%}, estimated {res.rms_error:.3%}); "
              f"LOR {res.lor:.4f} +- {res.lor_se:.4f} vs {ref['lor']:.4f} +- {ref['lor_se']:.4f} ({lor_dev:+.3%}); "
              f"hemilux {wall:.0f} s wall, {cpu:.0f} s CPU; Mitsuba at that error ({n_eq} rays per direction, "
              f"SE RMS {mi_rms:.3%}, {mi_vs_ref:.3%} from the reference) {mi_wall:.0f} s wall, {mi_cpu:.0f} s CPU")
    if args.out:
        (HERE / "data" / Path(args.out).name).write_text(json.dumps({"command": "python bench/optics_mitsuba.py " + " ".join(sys.argv[1:]),
                                                          "when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                                                          "rows": rows}, indent=1))


def convergence(args):
    """The downlight with 24 ... 192 facets around: I_max, LOR and the table's RMS difference from
    the finest, by hemilux."""
    out = {}
    for seg in args.segments:
        res, wall, cpu = _hemilux("downlight", seg, resolution=args.resolution, lamp_rays_n=args.lamp_rays,
                                  unit_rays_n=args.unit_rays, replicates=args.replicates, tolerance=args.tolerance)
        out[seg] = {"imax": res.max_intensity, "lor": res.lor, "lor_se": res.lor_se, "rms_error": res.rms_error,
                    "table": res.intensity.tolist(), "seconds_cpu": cpu}
        print(f"{seg} facets around: I_max {res.max_intensity:.1f} cd, LOR {res.lor:.4f} +- {res.lor_se:.4f}, "
              f"estimated table error {res.rms_error:.3%}; {cpu:.0f} s CPU")
    fine = np.array(out[max(out)]["table"])
    for seg, row in out.items():
        row["rms_vs_finest"] = float(np.sqrt(((np.array(row["table"]) - fine) ** 2).mean()) / fine.max())
        print(f"{seg}: table RMS difference from {max(out)} facets: {row['rms_vs_finest']:.3%} of I_max")
    if args.out:
        (HERE / "data" / Path(args.out).name).write_text(json.dumps({"command": "python bench/optics_mitsuba.py " + " ".join(sys.argv[1:]),
                                                          "rows": out}, indent=1))


def raycast_speed(args):
    """rays/s of solver/formfactors/raycast.py and of Mitsuba's ray_intersect on the same rays of
    the downlight (CPU seconds of this process; a shared machine gives relative figures only)."""
    from solver.formfactors.raycast import build_bvh, cast
    parts = parts_from_toml(EXAMPLES["downlight"])
    corners = np.concatenate([p["vertices"][p["triangles"]] for p in parts])
    c0 = time.process_time()
    bvh = build_bvh(corners)
    build = time.process_time() - c0
    sc = mitsuba_scene(parts)
    rng = np.random.default_rng(5)
    n = args.rays
    c, R = _bound(parts)
    sets = {}
    dirs = type_c(rng.uniform(0, 360, n), rng.uniform(0, 90, n))
    sets["parallel views (from outside)"] = _disk_rays(dirs, c, R, rng)
    p = rng.normal(size=(n, 3)) * 0.1
    p[:, 2] = -0.03
    d = -p / np.linalg.norm(p, axis=1)[:, None]
    sets["toward the lamp (continuations)"] = (p, d)
    o = rng.normal(size=(n, 3)) * 0.02
    v = rng.normal(size=(n, 3))
    sets["from within the lamp"] = (o, v / np.linalg.norm(v, axis=1)[:, None])
    out = {"triangles": len(corners), "build_seconds_cpu": build}
    warm = mi.Ray3f(mi.Point3f(0.0, 0.0, -1.0), mi.Vector3f(0.0, 0.0, 1.0))
    dr.eval(sc.ray_intersect(warm).t)  # the kernel's compilation, outside the timing
    for label, (o, d) in sets.items():
        c0 = time.process_time()
        h = cast(bvh, o, d)
        t_h = time.process_time() - c0
        ray = mi.Ray3f(mi.Point3f(*[mi.Float(o[:, k]) for k in range(3)]), mi.Vector3f(*[mi.Float(d[:, k]) for k in range(3)]))
        c0, w0 = time.process_time(), time.perf_counter()
        si = sc.ray_intersect(ray)
        dr.eval(si.t)
        t = np.array(si.t)
        t_m, w_m = time.process_time() - c0, time.perf_counter() - w0
        agree = float(np.mean(np.isclose(np.where(np.isfinite(t) & (t < 1e30), t, np.inf), h.distance, rtol=1e-5)
                              | (~np.isfinite(h.distance) & ~(t < 1e30))))
        out[label] = {"rays": n, "hemilux_rays_per_cpu_s": n / t_h, "mitsuba_rays_per_cpu_s": n / max(t_m, 1e-9),
                      "mitsuba_wall_s": w_m, "same_hits": agree}
        print(f"{label}: hemilux {n / t_h:,.0f} rays per CPU second, Mitsuba (Embree) {n / max(t_m, 1e-9):,.0f}; "
              f"same nearest hit {agree:.4%}")
    print(f"tree of {len(corners)} triangles built in {build:.2f} CPU s; load average {os.getloadavg()[0]:.1f}")
    if args.out:
        (HERE / "data" / Path(args.out).name).write_text(json.dumps({"command": "python bench/optics_mitsuba.py " + " ".join(sys.argv[1:]),
                                                          "load_average": os.getloadavg()[0], **out}, indent=1))


def main(argv=None):
    ap = argparse.ArgumentParser(description="Mitsuba 3 reference for luminaire optics (issue 21)")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("check")
    p.add_argument("--rays", type=int, default=200_000)
    p.add_argument("--out", default=None)
    p = sub.add_parser("reference")
    p.add_argument("names", nargs="*", default=list(EXAMPLES))
    p.add_argument("--rays", type=int, default=65_536, help="rays per table direction")
    p.add_argument("--flux-rays", type=int, default=1 << 24)
    p.add_argument("--bsdf", choices=("hemilux", "builtin"), default="hemilux")
    p.add_argument("--suffix", default="", help="appended to the json's name")
    for cmd in ("compare", "convergence"):
        p = sub.add_parser(cmd)
        if cmd == "compare":
            p.add_argument("names", nargs="*", default=list(EXAMPLES))
        else:
            p.add_argument("--segments", type=int, nargs="+", default=[24, 48, 96, 192])
        p.add_argument("--resolution", type=int, default=48)
        p.add_argument("--lamp-rays", type=int, default=1 << 16)
        p.add_argument("--unit-rays", type=int, default=16)
        p.add_argument("--replicates", type=int, default=4)
        p.add_argument("--tolerance", type=float, default=None, help="compare: let hemilux choose by a tolerance")
        p.add_argument("--mitsuba-rays", type=int, default=32768, help="compare: at most this many per direction")
        p.add_argument("--out", default=None, help="a json name under bench/data (optics_*.json)")
        p.add_argument("--workers", type=int, default=2, help="hemilux's processes (the commands' default here)")
    p = sub.add_parser("raycast")
    p.add_argument("--rays", type=int, default=200_000)
    p.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    {"check": check, "reference": reference, "compare": compare, "convergence": convergence,
     "raycast": raycast_speed}[args.cmd](args)


if __name__ == "__main__":
    main()
