"""Write the two bundled luminaires with optical materials (issue 21): run
`python blend_scenes/make_optics_scenes.py [--segments N]` from the repository root (after
make_lamps.py, whose spiral_cfl.obj and ballast.obj they use).

downlight/      the spiral CFL (900 lm) with its ballast housing in a faceted paraboloid of
                anodised aluminium: specular 0.85, diffuse 0.05, spread 3 degrees. The
                paraboloid's focus is the lamp's luminous centre, its focal length 50 mm; it
                runs from the ballast (where it meets the housing's side, its top ring 1 mm
                inside the housing, so no light leaks past) down to an opening 276 mm across,
                2.3 mm below the lamp's tip. downlight.toml, reflector.obj
covered_lamp/   the spiral CFL (900 lm) inside an opal globe: diffuse transmittance 0.5,
                reflectance 0.45 (both sides), a sphere of radius 62.9 mm whose top opening is
                the ballast housing's bottom disc (the same 48 vertices, so the globe and the
                housing close the lamp in). covered_lamp.toml, globe.obj

`--segments N` sets the reflector's facets around (default 48; the profile gets N / 2 rings),
for the convergence study; the globe keeps 48 around. Meshes are metres, z up, in the lamp frame
(solver/core/lamps.py: origin at the lamp's luminous centre). The scene files carry the new
`[[object]]` keys of issue 21 (specular, spread_deg, transmittance; docs/scene_files.md), which
`scene` and `photometry --scene` model through the luminaire optics (docs/optics.md).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from solver.core.lamps import ballast_housing, spiral_cfl  # noqa: E402
from solver.core.mesh import Mesh  # noqa: E402
from solver.formats.meshio import write_obj, write_text_atomic  # noqa: E402

FOCAL_M = 0.050  # paraboloid focal length; its vertex is FOCAL_M above the focus
OPEN_BELOW_TIP_M = 0.0023  # the opening plane below the lamp's lowest point
BALLAST = dict(bottom_radius_m=0.025, top_radius_m=0.016, height_m=0.032, segments=48)
GLOBE_CENTRE_Z_M = -0.015  # the globe's centre below the lamp's luminous centre
GLOBE_RINGS = 24

DOWNLIGHT_TOML = '''# The spiral CFL in a faceted anodised-aluminium paraboloid (issue 21): specular 0.85,
# diffuse 0.05, a 3 degree spread. Written by blend_scenes/make_optics_scenes.py. The optics keys
# (specular, spread_deg; docs/scene_files.md) go through the luminaire optics (docs/optics.md):
# python -m solver photometry --scene blend_scenes/downlight/downlight.toml --ies downlight.ies
unit = "m"
[solve]
method = "auto"
tolerance = 0.001
[[object]]
name = "Lamp"
mesh = "../spiral_cfl.obj"
role = "emitter"
flux_lm = 900
[[object]]
name = "Ballast"
mesh = "../ballast.obj"
role = "occluder"
reflectance = 0.5
[[object]]
name = "Reflector"
mesh = "reflector.obj"
role = "receiver"
reflectance = 0.05
specular = 0.85
spread_deg = 3.0
'''

COVERED_TOML = '''# The spiral CFL inside an opal globe (issue 21): diffuse transmittance 0.5, reflectance 0.45,
# on both sides. Written by blend_scenes/make_optics_scenes.py; the optics key (transmittance;
# docs/scene_files.md) goes through the luminaire optics (docs/optics.md):
# python -m solver photometry --scene blend_scenes/covered_lamp/covered_lamp.toml --ies covered_lamp.ies
unit = "m"
[solve]
method = "auto"
tolerance = 0.001
[[object]]
name = "Lamp"
mesh = "../spiral_cfl.obj"
role = "emitter"
flux_lm = 900
[[object]]
name = "Ballast"
mesh = "../ballast.obj"
role = "occluder"
reflectance = 0.5
[[object]]
name = "Globe"
mesh = "globe.obj"
role = "receiver"
reflectance = 0.45
transmittance = 0.5
'''


def _ballast_radius(z, bottom_z):
    b = BALLAST
    return b["bottom_radius_m"] + (b["top_radius_m"] - b["bottom_radius_m"]) * (z - bottom_z) / b["height_m"]


def paraboloid_top_z(lamp_top_z: float, focal_m: float = FOCAL_M, inside_m: float = 0.001) -> float:
    """Height where the paraboloid r^2 = 4 f (f - z) (focus at the origin, opening down) is
    `inside_m` inside the ballast housing's cone (bisection)."""
    lo, hi = lamp_top_z, focal_m
    for _ in range(200):
        z = 0.5 * (lo + hi)
        r = np.sqrt(4.0 * focal_m * (focal_m - z))
        if r > _ballast_radius(z, lamp_top_z) - inside_m:
            lo = z
        else:
            hi = z
    return 0.5 * (lo + hi)


def paraboloid(z_top: float, z_open: float, focal_m: float = FOCAL_M, segments: int = 48,
               rings: int | None = None, name: str = "reflector") -> Mesh:
    """A faceted paraboloid of revolution r^2 = 4 f (f - z) from z_top down to z_open, its inside
    (facing the focus at the origin) the front: `segments` around, `rings` along the profile
    (default segments / 2), rings equally spaced in the paraboloid's arc length so facets stay
    about square. Vertices lie on the paraboloid."""
    segments = int(segments)
    rings = max(1, segments // 2 if rings is None else int(rings))
    zs = np.linspace(z_top, z_open, 4001)
    rs = np.sqrt(4.0 * focal_m * (focal_m - zs))
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(zs), np.diff(rs)))])
    z = np.interp(np.linspace(0.0, s[-1], rings + 1), s, zs)
    r = np.sqrt(4.0 * focal_m * (focal_m - z))
    th = 2.0 * np.pi * np.arange(segments) / segments
    v = np.concatenate([np.stack([rr * np.cos(th), rr * np.sin(th), np.full(segments, zz)], 1)
                        for rr, zz in zip(r, z)])
    j, jn = np.arange(segments), (np.arange(segments) + 1) % segments
    tris = []
    for k in range(rings):
        a, b = k * segments, (k + 1) * segments
        tris += [np.stack([a + j, a + jn, b + jn], 1), np.stack([a + j, b + jn, b + j], 1)]
    t = np.concatenate(tris).astype(np.int64)
    return Mesh(v, _facing(v, t, inward=True), None, name)


def _facing(v, t, inward: bool):
    """Triangles re-wound so their normals point toward the z axis (inward) or away from it."""
    c = v[t]
    n = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    cen = c.mean(1)
    out = np.einsum("ti,ti->t", n[:, :2], cen[:, :2]) > 0
    flip = out if inward else ~out
    t = t.copy()
    t[flip] = t[flip][:, ::-1]
    return t


def globe(lamp_top_z: float, centre_z: float = GLOBE_CENTRE_Z_M, rings: int = GLOBE_RINGS,
          name: str = "globe") -> Mesh:
    """A sphere through the ballast housing's bottom ring (radius BALLAST bottom, at lamp_top_z,
    the same 48 vertices as solver.core.lamps.ballast_housing) with that disc as its opening;
    normals outward. `rings` latitude rings from the opening to the bottom pole."""
    m = BALLAST["segments"]
    r_hole = BALLAST["bottom_radius_m"]
    radius = float(np.hypot(r_hole, lamp_top_z - centre_z))
    top = np.arccos((lamp_top_z - centre_z) / radius)  # polar angle of the opening's rim
    pol = np.linspace(top, np.pi, rings + 1)[:-1]
    th = 2.0 * np.pi * np.arange(m) / m
    rim = np.stack([np.cos(th), np.sin(th), np.zeros(m)], 1)
    v = [np.stack([radius * np.sin(p) * np.cos(th), radius * np.sin(p) * np.sin(th),
                   np.full(m, centre_z + radius * np.cos(p))], 1) for p in pol]
    v[0] = rim * r_hole + np.array([0.0, 0.0, lamp_top_z])  # exactly the housing's ring
    v.append(np.array([[0.0, 0.0, centre_z - radius]]))
    v = np.concatenate(v)
    j, jn = np.arange(m), (np.arange(m) + 1) % m
    tris = []
    for k in range(rings - 1):
        a, b = k * m, (k + 1) * m
        tris += [np.stack([a + j, b + j, b + jn], 1), np.stack([a + j, b + jn, a + jn], 1)]
    pole, last = len(v) - 1, (rings - 1) * m
    tris.append(np.stack([last + j, np.full(m, pole), last + jn], 1))
    t = np.concatenate(tris).astype(np.int64)
    c = v[t]
    n = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    flip = np.einsum("ti,ti->t", n, c.mean(1) - np.array([0.0, 0.0, centre_z])) < 0
    t[flip] = t[flip][:, ::-1]
    return Mesh(v, t, None, name)


def downlight_reflector(segments: int = 48, rings: int | None = None) -> Mesh:
    """The bundled downlight's reflector with `segments` facets around."""
    lamp = spiral_cfl()
    top, tip = float(lamp.vertices[:, 2].max()), float(lamp.vertices[:, 2].min())
    return paraboloid(paraboloid_top_z(top), tip - OPEN_BELOW_TIP_M, FOCAL_M, segments, rings)


def luminaire_parts(kind: str, segments: int = 48) -> dict:
    """{name: Mesh} of a bundled optics luminaire ("downlight" or "covered_lamp") in the lamp frame:
    Lamp, Ballast and Reflector or Globe."""
    lamp = spiral_cfl()
    top = float(lamp.vertices[:, 2].max())
    parts = {"Lamp": lamp, "Ballast": ballast_housing(top, **BALLAST)}
    if kind == "downlight":
        parts["Reflector"] = downlight_reflector(segments)
    elif kind == "covered_lamp":
        parts["Globe"] = globe(top)
    else:
        raise ValueError(f"unknown luminaire {kind!r}")
    return parts


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--segments", type=int, default=48, help="reflector facets around (default 48)")
    args = ap.parse_args(argv)
    down, cov = HERE / "downlight", HERE / "covered_lamp"
    down.mkdir(exist_ok=True)
    cov.mkdir(exist_ok=True)
    write_obj(down / "reflector.obj", downlight_reflector(args.segments))
    write_text_atomic(down / "downlight.toml", DOWNLIGHT_TOML)
    write_obj(cov / "globe.obj", luminaire_parts("covered_lamp")["Globe"])
    write_text_atomic(cov / "covered_lamp.toml", COVERED_TOML)
    for p in sorted(list(down.iterdir()) + list(cov.iterdir())):
        print(f"wrote {p.relative_to(HERE.parent)} ({p.stat().st_size / 1024:.0f} kB)")


if __name__ == "__main__":
    main()
