"""The scene file (TOML, read by formats/toml.py): -> (Scene, SolveSettings).

    unit = "m"                 # m, cm, mm: length unit of the mesh and points files
    [solve]
    method = "auto"            # as the irradiance command's --method (the direct stage)
    resolution = 0             # 0: the method's default
    indirect = true            # false: direct light only (reflectances ignored)
    tolerance = 0.001          # stop when unshot flux < tolerance x emitted flux
    max_iterations = 100       # cap on shooting iterations
    exchange_resolution = 0    # patch-to-patch hemicube; 0: the default (radiosity.EXCHANGE_RESOLUTION)
    lamp_samples = 256         # lamp patches sampled for the lamp side of the balance; 0: all
    accuracy = 0.005           # direct stage: target relative RMS error (as the irradiance command's
                               # --tolerance); absent: the command's --tolerance or its default 0.005
    lamp_stand_in = true       # a coarse stand-in for lamps that only absorb, in the exchange rows
                               # far from them (false: their fine mesh in every row, slower;
                               # docs/radiosity.md section 1)
    bright_gather = true       # false: small bright objects (a ballast) gathered in hemicube pixels
                               # like every other patch instead of by focused views (section 1, 5.)
    [[object]]
    name = "Lamp"
    mesh = "lamp.obj"          # OBJ or PLY, path relative to this file
    role = "emitter"           # emitter | receiver | occluder
    flux_lm = 900              # emitters: exactly one of flux_lm, flux_w, exitance_w_m2
    reflectance = 0.0          # optional, default 0: diffuse reflectance
    patch_size = 0.05          # optional, metres; absent or 0: the mesh's own triangles
    # materials beyond Lambert (issue 21; core/materials.py, docs/scene_files.md), all optional:
    specular = 0.85            # mirror reflectance, or
    specular_table = [[0, 0.8], [60, 0.85], [90, 0.95]]   # [theta_deg, rho] against incidence
    spread_deg = 3.0           # semi-specular lobe, Gaussian sigma, 0-45 (0: a perfect mirror)
    transmittance = 0.5        # diffuse transmittance (opal): both sides
    transmittance_regular = 0.9  # straight through (a clear pane): both sides
    ior = 1.5                  # a dielectric pane: Fresnel reflectance and transmittance
    back = { reflectance = 0.8 }  # the back side's reflection keys (default: black, or the
                               # front's when the object transmits)
    [[grid]]
    name = "Workplane"
    points = "grid.csv"        # header x,y,z,nx,ny,nz, relative to this file

Unknown keys, wrong types, missing files and everything validate_scene refuses raise SolverError
naming the file and the key (a bad material value names the file, the object and the key). `tolerance` is the radiosity stopping rule (unshot flux), `accuracy`
the direct stage's target error (accuracy/resolution.py); the scene command's --tolerance overrides
`accuracy`. patch_size is in metres whatever `unit` says (as --patch-size).
"""
from __future__ import annotations

import hashlib
from pathlib import Path

from ..core.errors import SolverError
from ..core.scene import Grid, Scene, SceneObject, SolveSettings, validate_scene
from .meshio import UNITS, read_mesh_report, read_points_csv
from .toml import check_keys, read_toml, table

TOP_KEYS = {"unit", "solve", "object", "grid"}
SOLVE_KEYS = {"method": str, "resolution": int, "indirect": bool, "tolerance": float,
              "max_iterations": int, "exchange_resolution": int, "lamp_samples": int, "accuracy": float,
              "lamp_stand_in": bool, "bright_gather": bool}
OBJECT_KEYS = {"name": str, "mesh": str, "role": str, "flux_lm": float, "flux_w": float,
               "exitance_w_m2": float, "reflectance": float, "patch_size": float,
               "specular": float, "spread_deg": float, "transmittance": float, "transmittance_regular": float,
               "ior": float}
# material keys that are not scalars: checked by core/materials.material_from_keys
OBJECT_TABLES = ("specular_table", "back")
GRID_KEYS = {"name": str, "points": str}


def _check_distinct(path, objects) -> None:
    """Two objects with the same mesh (the same file, or copies of it) would lie on each other:
    each hides the other (two lamps sharing spiral.obj gave E = 0 everywhere). Refused."""
    seen = {}
    for o in objects:
        key = hashlib.sha256(o.mesh.vertices.tobytes() + o.mesh.triangles.tobytes()).digest()
        if key in seen:
            raise SolverError(f"{path}: objects {seen[key]!r} and {o.name!r} have the same mesh (the same "
                              f"place): each would hide the other; give each its own mesh file")
        seen[key] = o.name


def read_scene_file(path, console=None, *, warn=None) -> tuple[Scene, SolveSettings, dict]:
    """Read and validate a scene file. Returns (scene, settings, info) where info holds the input
    unit and the resolved file paths. warn(text), or console.warn, receives mesh-cleaning notes."""
    path = Path(path)
    warn = warn if warn is not None else None if console is None else console.warn
    doc = read_toml(path, "scene file")
    check_keys(path, None, doc, sorted(TOP_KEYS))
    unit = doc.get("unit", "m")
    if unit not in UNITS:
        raise SolverError(f"{path}: unit must be one of {', '.join(UNITS)}, got {unit!r}")
    solve = table(path, "[solve]", doc.get("solve", {}), SOLVE_KEYS)
    settings = SolveSettings(**solve)
    objs, grids = doc.get("object", []), doc.get("grid", [])
    if not isinstance(objs, list) or not isinstance(grids, list):
        raise SolverError(f"{path}: use [[object]] and [[grid]] (arrays of tables)")
    base = path.parent
    info = {"unit": unit, "meshes": {}, "grids": {}}
    scene = Scene()
    for i, o in enumerate(objs):
        if not isinstance(o, dict):
            raise SolverError(f"{path}: object {i + 1} must be a table")
        where = f"object {o['name']!r}" if isinstance(o.get("name"), str) else f"object {i + 1}"
        check_keys(path, where, o, [*OBJECT_KEYS, *OBJECT_TABLES])
        t = table(path, where, {k: v for k, v in o.items() if k not in OBJECT_TABLES}, OBJECT_KEYS,
                  ("name", "mesh", "role"))
        mesh_path = base / t["mesh"]
        if not mesh_path.is_file():
            raise SolverError(f"{path}: object {t['name']!r}: mesh {t['mesh']!r} not found ({mesh_path})")
        mesh, report = read_mesh_report(mesh_path, unit)
        if report.changed and warn is not None:
            warn(f"object {t['name']!r} ({mesh_path}): {report}")
        info["meshes"][t["name"]] = str(mesh_path)
        scene.objects.append(SceneObject(
            name=t["name"], mesh=mesh, role=t["role"], flux_lm=t.get("flux_lm"), flux_w=t.get("flux_w"),
            exitance_w_m2=t.get("exitance_w_m2"), reflectance=t.get("reflectance", 0.0),
            patch_size_m=t.get("patch_size") or None, specular=t.get("specular"),
            specular_table=o.get("specular_table"), spread_deg=t.get("spread_deg"),
            transmittance=t.get("transmittance"), transmittance_regular=t.get("transmittance_regular"),
            ior=t.get("ior"), back=o.get("back")))
    _check_distinct(path, scene.objects)
    for i, g in enumerate(grids):
        t = table(path, f"grid {i + 1}", g, GRID_KEYS, ("name", "points"))
        pts_path = base / t["points"]
        if not pts_path.is_file():
            raise SolverError(f"{path}: grid {t['name']!r}: points {t['points']!r} not found ({pts_path})")
        pts, nrm = read_points_csv(pts_path, unit)
        info["grids"][t["name"]] = str(pts_path)
        scene.grids.append(Grid(t["name"], pts, nrm))
    try:
        validate_scene(scene)
    except SolverError as exc:
        raise SolverError(f"{path}: {exc}") from None
    return scene, settings, info
