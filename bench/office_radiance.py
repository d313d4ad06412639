"""Radiance 6 (`rtrace -I`, binaries bundled with the pyradiance wheel) on a hemilux scene file.

    ff = radiance_scene_grid(toml_path, params=[...], lamp="light", nproc=2) -> (E_lux (R,), seconds, info)

The scene file (solver/formats/scenefile.py) becomes a Radiance scene with no code shared with
the solver's physics (the meshes and points are read by solver.formats, which only parses):

* every emitter: its triangles as ``polygon``s of material ``light`` (each polygon a source, found
  by shadow rays) or ``glow`` with radius 0 (never a source: found only by ambient rays), of
  radiance L = M / pi in Radiance's watts, M = flux_lm / area / 179 (Radiance's luminous efficacy
  of its white, 179 lm/W: illuminance = 179 (0.265 R + 0.670 G + 0.065 B)). A Lambertian surface
  of exitance M has radiance M / pi (Lambert's law; Cohen & Wallace 1993, ch. 2). Back sides are black (m_light).
* every other object: its triangles as ``polygon``s of ``plastic`` grey rho rho rho, specularity 0,
  roughness 0 (a Lambertian reflector of reflectance rho; Radiance's plastic is two-sided, the
  scene's back sides are never seen: the room faces inwards, the desk and ballasts are closed).
* grid points: ``rtrace -I`` rays from the point along its normal; virtual, they block nothing.

The scene is scaled so the emitters' median edge is >= 100 units (bench/peers.py: Radiance's
absolute tolerances, FTINY, bite on millimetre triangles); illuminance is scale-invariant and
-ar is relative to the scene size, so no other option depends on the scale.
"""
from __future__ import annotations

import os
import shutil
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
LUMINOUS_EFFICACY = 179.0  # lm/W, Radiance's white (rtrace(1), "illuminance = 179 * ...")
GREY = np.array([0.265, 0.670, 0.065])  # Radiance's luminance weights (ray.h, rad.h bright())


def read_scene(toml_path):
    """(objects [(name, role, corners (T,3,3) m, rho, flux_lm)], points (R,3) m, normals (R,3))."""
    import sys
    sys.path.insert(0, str(ROOT))
    from solver.formats.meshio import read_mesh, read_points_csv
    toml_path = Path(toml_path)
    doc = tomllib.loads(toml_path.read_text())
    unit = doc.get("unit", "m")
    objs = []
    for o in doc["object"]:
        m = read_mesh(toml_path.parent / o["mesh"], unit)
        objs.append((o["name"], o["role"], m.corners, float(o.get("reflectance", 0.0)), o.get("flux_lm")))
    p, n = read_points_csv(toml_path.parent / doc["grid"][0]["points"], unit, warn=lambda *a: None)
    return objs, np.asarray(p, float), np.asarray(n, float)


def _area(c):
    return 0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1)


def scene_text(objs, scale, lamp="light"):
    out = []
    for k, (name, role, c, rho, flux) in enumerate(objs):
        mat = f"m{k}"
        if role == "emitter":
            if flux is None:
                raise ValueError("emitters must be given in flux_lm")
            m_w = flux / _area(c).sum() / LUMINOUS_EFFICACY       # exitance, Radiance watts / m2
            L = m_w / np.pi                                        # Lambertian: L = M / pi
            if lamp == "light":
                out.append(f"void light {mat}\n0\n0\n3 {L:.10g} {L:.10g} {L:.10g}\n")
            elif lamp == "glow":
                out.append(f"void glow {mat}\n0\n0\n4 {L:.10g} {L:.10g} {L:.10g} 0\n")
            else:
                raise ValueError("lamp must be 'light' or 'glow'")
        else:
            out.append(f"void plastic {mat}\n0\n0\n5 {rho:.6g} {rho:.6g} {rho:.6g} 0 0\n")
        cs = c * scale
        out.append("\n".join(f"{mat} polygon {name}.{i}\n0\n0\n9 " + " ".join(f"{x:.10g}" for x in row)
                             for i, row in enumerate(cs.reshape(len(cs), 9))) + "\n")
    return "".join(out)


def auto_scale(objs):
    c = np.concatenate([o[2] for o in objs if o[1] == "emitter"])
    edge = np.median(np.linalg.norm(c - np.roll(c, 1, axis=1), axis=2))
    return 10.0 ** max(0.0, np.ceil(np.log10(100.0 / edge)))


def radiance_scene_grid(toml_path, params, lamp="light", nproc=2, scale=None, keep_dir=None):
    """Illuminance (lux) at the scene's first grid by `rtrace -h -I -n nproc params`; returns
    (E (R,), seconds of oconv + rtrace, info)."""
    import pyradiance as pr
    from peers import rtrace_irradiance  # bench/peers.py (this file's folder is on sys.path)
    objs, P, N = read_scene(toml_path)
    scale = auto_scale(objs) if scale is None else float(scale)
    work = keep_dir or tempfile.mkdtemp(prefix="hemilux_office_rad_")
    try:
        rad = os.path.join(work, "scene.rad")
        Path(rad).write_text(scene_text(objs, scale, lamp))
        t0 = time.perf_counter()
        octree = os.path.join(work, "scene.oct")
        Path(octree).write_bytes(pr.oconv(rad, warning=False))
        vals = rtrace_irradiance(octree, P * scale, N, nproc, params, digits=12)
        secs = time.perf_counter() - t0
    finally:
        if keep_dir is None:
            shutil.rmtree(work, ignore_errors=True)
    e = LUMINOUS_EFFICACY * (vals @ GREY)
    return e, secs, dict(lamp=lamp, params=list(params), nproc=int(nproc), scale=scale,
                         rgb_spread=float(np.max(np.ptp(vals, axis=1))))


if __name__ == "__main__":
    import sys
    e, s, info = radiance_scene_grid(ROOT / "blend_scenes/office/office.toml", sys.argv[2:],
                                     lamp=sys.argv[1])
    print(f"{s:.1f} s mean {e.mean():.3f} min {e.min():.3f} max {e.max():.3f}  {info}")
