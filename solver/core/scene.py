"""The scene every radiosity solve reads: objects with roles, reflectances and fluxes, and grids.

    Scene(objects=[SceneObject(name, mesh, role, flux_lm=..|flux_w=..|exitance_w_m2=..,
                               reflectance=0.0, patch_size_m=None, specular=None, ...), ...],
          grids=[Grid(name, points, normals), ...])
    SolveSettings(method="auto", resolution=None, indirect=True, tolerance=1e-3,
                  max_iterations=100, exchange_resolution=None, lamp_samples=256, accuracy=None)

tolerance is the radiosity stopping rule (unshot flux over emitted); accuracy is the direct stage's
target relative RMS error (compute_irradiance's tolerance: auto picks the resolution per lamp and
the summary carries the estimate; None keeps the fixed settings, auto = focused 48, and still
estimates their error). The scene command passes --tolerance (default 0.005) as accuracy.

Roles (issue 9): an "emitter" emits its flux uniformly over its surface (exitance = flux / area, as
compute_irradiance); a "receiver" reports E per patch; an "occluder" takes part (blocks, reflects,
absorbs) but reports nothing. Every surface blocks light for every other, receivers included. A
Grid is a set of virtual measurement points with normals: they see the scene and block nothing.

Reflectance: diffuse, 0 <= rho < 1, default 0 (a scene without reflectances gives the direct-only
answer). Surfaces reflect from their front side (the right-hand normal of the triangles, as
emitters emit); light striking a back side is absorbed there. Meshes are in metres (read them with
formats.meshio.read_mesh(path, unit) or build them with mesh.mesh_from_arrays).

Materials beyond Lambert (issue 21; core/materials.py, docs/optics.md): specular, specular_table,
spread_deg, transmittance, transmittance_regular, ior and back (a dict of the back side's
reflection keys), each None when not given. An object without them (SceneObject.is_lambertian) is
today's surface; `material` is the Material of both sides (materials.material_from_keys, which
refuses every bad value with one line naming the object and the key).

validate_scene(scene) raises SolverError for: a bad material value (material_from_keys), no emitter, two objects or grids of one name (or a
name that is not a file name), an unknown role, rho outside [0, 1), an emitter with none or more
than one of flux_lm / flux_w / exitance_w_m2, a flux on a non-emitter, emitters mixing lm and W
(exitance_w_m2 counts as W), a patch size <= 0, grids of the wrong shape, and grid points inside a
closed solid (outward-oriented closed mesh; generalised winding number, Jacobson et al. 2013).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from .errors import SolverError
from .materials import Material, lambertian, material_from_keys
from .mesh import Mesh, is_closed, orientation, triangle_geometry

ROLES = ("emitter", "receiver", "occluder")
FLUX_KINDS = ("flux_lm", "flux_w", "exitance_w_m2")
# the material keys beyond `reflectance` (core/materials.py); None = not given
OPTICS_KEYS = ("specular", "specular_table", "spread_deg", "transmittance", "transmittance_regular", "ior")
_NAME = re.compile(r"^[A-Za-z0-9_.\- ]+$")


@dataclass
class SceneObject:
    name: str
    mesh: Mesh
    role: str = "receiver"
    flux_lm: float | None = None
    flux_w: float | None = None
    exitance_w_m2: float | None = None
    reflectance: float = 0.0
    patch_size_m: float | None = None  # None or 0: the mesh's own triangles
    specular: float | None = None  # mirror reflectance (front; both sides of a transmitter)
    specular_table: list | tuple | None = None  # [[theta_deg, rho], ...] instead of specular
    spread_deg: float | None = None  # semi-specular lobe, Gaussian sigma (0: a perfect mirror)
    transmittance: float | None = None  # diffuse (opal)
    transmittance_regular: float | None = None  # straight through (a clear pane)
    ior: float | None = None  # a dielectric pane: Fresnel instead of constants
    back: dict | None = None  # the back side's reflection keys (reflectance, specular, ...)

    @property
    def optics_keys(self) -> dict:
        """The material keys given beyond `reflectance` (empty for today's surfaces)."""
        return {k: getattr(self, k) for k in OPTICS_KEYS if getattr(self, k) is not None}

    @property
    def is_lambertian(self) -> bool:
        """Today's surface: no key beyond `reflectance` (or keys that leave it so: specular 0)."""
        if not self.optics_keys and self.back is None:
            return True
        return self.material.is_lambertian

    @property
    def material(self) -> Material:
        """Both sides' Material (SolverError naming the object and the key for a bad value)."""
        if not self.optics_keys and self.back is None:
            return lambertian(self.reflectance)
        return material_from_keys(self.name, {"reflectance": self.reflectance, **self.optics_keys}, self.back)

    @property
    def flux_kind(self) -> str | None:
        given = [k for k in FLUX_KINDS if getattr(self, k) is not None]
        return given[0] if len(given) == 1 else None


@dataclass
class Grid:
    name: str
    points: np.ndarray  # (G, 3) metres
    normals: np.ndarray  # (G, 3) unit


@dataclass
class Scene:
    objects: list = field(default_factory=list)
    grids: list = field(default_factory=list)

    def by_role(self, role: str) -> list:
        return [o for o in self.objects if o.role == role]

    @property
    def has_optics(self) -> bool:
        """Some object has a material beyond Lambert (the scene solve then models its luminaires'
        optics: solves/radiosity/luminaires.py)."""
        return any(not o.is_lambertian for o in self.objects)

    @property
    def result_unit(self) -> str:
        """'lux' when the emitters are given in lm, else 'W/m2'."""
        return "lux" if any(o.flux_lm is not None for o in self.by_role("emitter")) else "W/m2"

    @property
    def flux_unit(self) -> str:
        return "lm" if self.result_unit == "lux" else "W"


@dataclass
class SolveSettings:
    method: str = "auto"            # direct stage: compute_irradiance's method
    resolution: int | None = None   # direct stage: None or 0 = the method's default
    indirect: bool = True           # False: direct light only, reflectances ignored
    tolerance: float = 1e-3         # stop when unshot flux < tolerance x emitted flux
    max_iterations: int = 100       # cap on Jacobi shooting iterations
    exchange_resolution: int | None = None  # patch-to-patch hemicube (None: EXCHANGE_RESOLUTION)
    lamp_samples: int = 256         # lamp patches for the lamp-side balance (0: every patch)
    memory_budget_bytes: int = 1 << 30  # stored form-factor rows; beyond it rows are recomputed
    accuracy: float | None = None   # direct stage: target relative RMS error (None: fixed settings)
    lamp_stand_in: bool = True      # coarse stand-in for absorbing lamps in far exchange rows
    bright_gather: bool = True      # small bright objects gathered by focused views (radiosity/gather.bright_objects)


def _check_number(what: str, value, lo=None, hi=None, lo_open=False, hi_open=False):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise SolverError(f"{what} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise SolverError(f"{what} must be finite, got {value!r}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise SolverError(f"{what} must be {'>' if lo_open else '>='} {lo:g}, got {v:g}")
    if hi is not None and (v > hi or (hi_open and v == hi)):
        raise SolverError(f"{what} must be {'<' if hi_open else '<='} {hi:g}, got {v:g}")
    return v


def winding_numbers(points: np.ndarray, mesh: Mesh) -> np.ndarray:
    """Generalised winding number of each point w.r.t. a triangle mesh: the sum of the signed solid
    angles of its triangles over 4 pi (van Oosterom & Strackee 1983 for the solid angle; Jacobson,
    Kavan & Sorkine-Hornung 2013). About 1 inside an outward closed mesh, 0 outside."""
    c = mesh.corners
    out = np.zeros(len(points))
    step = max(1, 2_000_000 // max(len(c), 1))
    for s in range(0, len(points), step):
        d = c[None, :, :, :] - points[s:s + step, None, None, :]  # (P, T, 3, 3)
        a, b, e = d[:, :, 0], d[:, :, 1], d[:, :, 2]
        la, lb, le = (np.linalg.norm(x, axis=-1) for x in (a, b, e))
        num = np.einsum("pti,pti->pt", a, np.cross(b, e))
        den = (la * lb * le + np.einsum("pti,pti->pt", a, b) * le + np.einsum("pti,pti->pt", a, e) * lb
               + np.einsum("pti,pti->pt", b, e) * la)
        out[s:s + step] = (2.0 * np.arctan2(num, den)).sum(1) / (4.0 * np.pi)
    return out


def validate_scene(scene: Scene) -> None:
    """Raise SolverError for a scene no solve can run (see the module docstring)."""
    names = set()
    for kind, items in (("object", scene.objects), ("grid", scene.grids)):
        for it in items:
            if not isinstance(it.name, str) or not _NAME.match(it.name) or it.name in (".", ".."):
                raise SolverError(f"{kind} name {it.name!r}: use letters, digits, spaces, '_', '-', '.'")
            if it.name.lower() in names or it.name.lower() == "summary":
                raise SolverError(f"two objects or grids are named {it.name!r} (names must be unique; "
                                  f"'summary' is reserved)")
            names.add(it.name.lower())
    emitters = []
    for o in scene.objects:
        if o.role not in ROLES:
            raise SolverError(f"object {o.name!r}: role {o.role!r} is not one of {', '.join(ROLES)}")
        if not isinstance(o.mesh, Mesh):
            raise SolverError(f"object {o.name!r}: mesh must be a solver.Mesh")
        o.reflectance = _check_number(f"object {o.name!r}: reflectance", o.reflectance, 0.0, 1.0,
                                      hi_open=True)
        _ = o.material  # its keys checked: one line naming the object and the key
        if o.patch_size_m is not None:
            ps = _check_number(f"object {o.name!r}: patch_size", o.patch_size_m, 0.0)
            o.patch_size_m = ps if ps > 0 else None
        given = [k for k in FLUX_KINDS if getattr(o, k) is not None]
        if o.role == "emitter":
            if len(given) != 1:
                raise SolverError(f"emitter {o.name!r}: give exactly one of {', '.join(FLUX_KINDS)}"
                                  + (f" (got {', '.join(given)})" if given else ""))
            _check_number(f"emitter {o.name!r}: {given[0]}", getattr(o, given[0]), 0.0, lo_open=True)
            if is_closed(o.mesh) and orientation(o.mesh) == "inward":
                raise SolverError(f"emitter {o.name!r}: its normals point inward (it would emit into "
                                  "itself); flip its faces")
            emitters.append(o)
        elif given:
            raise SolverError(f"object {o.name!r} is a {o.role}: {given[0]} is only for emitters")
    if not emitters:
        raise SolverError("the scene has no emitter (an object with role = \"emitter\")")
    kinds = {"lm" if o.flux_lm is not None else "W" for o in emitters}
    if len(kinds) > 1:
        raise SolverError("emitters mix lm and W (flux_lm with flux_w or exitance_w_m2): use one unit")
    solids = [o for o in scene.objects if is_closed(o.mesh) and orientation(o.mesh) == "outward"]
    for g in scene.grids:
        p = np.asarray(g.points, dtype=np.float64)
        n = np.asarray(g.normals, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3 or n.shape != p.shape or len(p) == 0:
            raise SolverError(f"grid {g.name!r}: points and normals must be (G, 3) arrays, G >= 1")
        if not (np.isfinite(p).all() and np.isfinite(n).all()):
            raise SolverError(f"grid {g.name!r}: non-finite coordinates")
        ln = np.linalg.norm(n, axis=1)
        if (ln <= 1e-12).any():
            raise SolverError(f"grid {g.name!r}: zero-length normal at point {int(np.argmax(ln <= 1e-12))}")
        g.points, g.normals = p, n / ln[:, None]
        for o in solids:
            lo, hi = o.mesh.vertices.min(0), o.mesh.vertices.max(0)
            box = np.nonzero(((p >= lo) & (p <= hi)).all(1))[0]
            if len(box) == 0:
                continue
            inside = box[winding_numbers(p[box], o.mesh) > 0.5]
            if len(inside):
                i = int(inside[0])
                raise SolverError(f"grid {g.name!r}: point {i} ({p[i][0]:g}, {p[i][1]:g}, {p[i][2]:g}) "
                                  f"is inside the solid {o.name!r}")


def emitted_flux(o: SceneObject) -> float:
    """An emitter's flux (lm or W): given, or its exitance x its area."""
    area = float(triangle_geometry(o.mesh.corners)[2].sum())
    if o.exitance_w_m2 is not None:
        return float(o.exitance_w_m2) * area
    return float(o.flux_lm if o.flux_lm is not None else o.flux_w)
