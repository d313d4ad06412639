"""The sweep file (TOML, read by formats/toml.py) -> Sweep: the lamp variants and what to measure.

The format is described in the package docstring (solver/sweep/__init__.py). Every mistake in the
file raises a SolverError of one line naming the file and the key.
"""
from __future__ import annotations

import hashlib
import importlib.util
import inspect
import itertools
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.constants import DEFAULT_TOLERANCE, FLUX_RANGE, TOLERANCE_RANGE
from ..core import lamps
from ..core.errors import SolverError
from ..core.mesh import orientation
from ..formats.meshio import MESH_SUFFIXES, UNITS, read_mesh, read_points_csv
from ..formats.toml import check_keys, number, read_toml
from ..solves.direct import METHODS, RESOLUTION_RANGE
from ..solves.escape import ESCAPE_METHODS
from ..solves.photometry import SYMMETRIES, check_steps

SWEEP_FORMAT = 1  # part of every variant's hash: bump when a variant's results change meaning
GENERATORS = ("spiral_cfl", "stick_3u")  # lamps.py functions a sweep may call
ESCAPE_DEFAULTS = {"method": "hemicube", "resolution": None, "max_samples": 1000, "patch_size_m": None}
IRRADIANCE_DEFAULTS = {"method": "auto", "resolution": None}
PHOTOMETRY_DEFAULTS = {"c_step_deg": 5.0, "gamma_step_deg": 2.5, "resolution": None, "symmetry": "auto"}


@dataclass
class Variant:
    label: str  # v01, v02, ... in sweep order
    params: dict  # what the user set (fixed and varied keyword arguments, or {"mesh": name})
    lamp: dict  # what the worker builds: {"generator", "kwargs"} or {"mesh_name", "mesh_bytes", "unit"}
    id: str = ""  # hash of lamp and measure settings


@dataclass
class Sweep:
    path: Path
    variants: list
    param_names: list  # results.csv's parameter columns: fixed, then varied
    varied: list  # the parameters that differ between variants
    measure: dict  # normalised settings (what the hash covers, without the receivers' arrays)
    points: np.ndarray | None = None
    normals: np.ndarray | None = None
    unit: str = "m"
    inputs: tuple = ()  # every file the sweep reads (its outputs must not overwrite them)




def _err(path, msg) -> SolverError:
    return SolverError(f"{path}: {msg}")


def _number(path, where: str, value, *, positive=False, integer=False):
    return number(path, where, value, positive=positive, integer=integer)


def _generator_params(name: str) -> dict:
    """{keyword: default} of a whitelisted lamp generator (the mesh name excluded)."""
    sig = inspect.signature(getattr(lamps, name))
    return {k: p.default for k, p in sig.parameters.items()
            if p.kind is p.KEYWORD_ONLY and k != "name"}


def _param_value(path, generator: str, key: str, value, defaults: dict):
    if key not in defaults:
        raise _err(path, f"{generator} has no parameter {key!r}; its parameters: {', '.join(defaults)}")
    default = defaults[key]
    if isinstance(default, bool):  # capped = true / false (not 0 or 1)
        if not isinstance(value, bool):
            raise _err(path, f"{key}: expected true or false, got {value!r}")
        return value
    integer = isinstance(default, int)
    value = _number(path, f"{key}", value, integer=integer)
    return value if integer else float(value)


def _generator_variants(path, lamp: dict, variant_tables) -> tuple[list, list]:
    name = lamp["generator"]
    if not isinstance(name, str) or name not in GENERATORS:
        raise _err(path, f"[lamp] generator {name!r} is unknown; choose one of {', '.join(GENERATORS)}")
    defaults = _generator_params(name)
    fixed = lamp.get("fixed", {})
    vary = lamp.get("vary", {})
    if not isinstance(fixed, dict) or not isinstance(vary, dict):
        raise _err(path, "[lamp.fixed] and [lamp.vary] must be tables")
    fixed = {k: _param_value(path, name, k, v, defaults) for k, v in fixed.items()}
    if "vary" in lamp and variant_tables:
        raise _err(path, "use either [lamp.vary] (a grid) or [[variant]] tables, not both")
    if "vary" in lamp and not vary:  # without the table: the one lamp of [lamp.fixed]
        raise _err(path, "[lamp.vary] is empty: nothing to vary (give it lists of values, use [[variant]] "
                         "tables, or leave it out to measure the one lamp of [lamp.fixed])")
    combos = []
    if variant_tables:
        for i, table in enumerate(variant_tables):
            if not isinstance(table, dict) or not table:
                raise _err(path, f"[[variant]] {i + 1}: expected a table of {name} parameters")
            both = sorted(set(table) & set(fixed))
            if both:
                raise _err(path, f"[[variant]] {i + 1}: {both[0]!r} is also in [lamp.fixed]")
            combos.append({k: _param_value(path, name, k, v, defaults) for k, v in table.items()})
        names = list(dict.fromkeys(k for c in combos for k in c))
    else:
        grid = {}
        for key, values in vary.items():
            if key in fixed:
                raise _err(path, f"{key!r} is both in [lamp.fixed] and [lamp.vary]")
            if not isinstance(values, list) or not values:
                raise _err(path, f"[lamp.vary] {key}: expected a non-empty list of values")
            grid[key] = [_param_value(path, name, key, v, defaults) for v in values]
            if len(set(grid[key])) != len(grid[key]):
                raise _err(path, f"[lamp.vary] {key}: a value is repeated")
        names = list(grid)
        combos = [dict(zip(names, values)) for values in itertools.product(*grid.values())]
    variants = []
    for combo in combos:
        kwargs = {**defaults, **fixed, **combo}  # the full call: a changed default recomputes
        variants.append(Variant("", {**fixed, **combo}, {"generator": name, "kwargs": kwargs}))
    return variants, list(fixed) + [n for n in names if n not in fixed]


def _mesh_variants(path, lamp: dict, unit: str) -> tuple[list, list]:
    meshes = lamp["meshes"]
    if not isinstance(meshes, list) or not meshes or not all(isinstance(m, str) for m in meshes):
        raise _err(path, "[lamp] meshes: expected a non-empty list of mesh file names")
    variants = []
    for name in meshes:
        file = (path.parent / name)
        if file.suffix.lower() not in MESH_SUFFIXES:
            raise _err(path, f"[lamp] meshes: {name}: expected a {' or '.join(MESH_SUFFIXES)} file")
        try:
            data = file.read_bytes()
        except OSError as exc:
            raise _err(path, f"[lamp] meshes: {name}: cannot read ({exc.strerror or exc})") from None
        _check_mesh(path, file, unit)
        variants.append(Variant("", {"mesh": name},
                                {"mesh_name": file.name, "mesh_bytes": data, "unit": unit}))
    return variants, ["mesh"]



def _check_mesh(path, file: Path, unit: str) -> None:
    """A lamp mesh of [lamp] meshes read and checked as the commands check an emitter (readable,
    some triangle with an area, normals outward): its mistakes are the sweep file's, refused
    before anything is computed, named by the user's file."""
    try:
        emitter = read_mesh(file, unit)
    except SolverError as exc:
        raise _err(path, f"[lamp] meshes: {exc}") from None
    if orientation(emitter) == "inward":
        raise _err(path, f"[lamp] meshes: {file}: the emitter's normals point inward; fix the mesh")


def _options(path, where: str, value, defaults: dict, checks: dict) -> dict | None:
    """true/false or a table of options over defaults; None when off."""
    if value is False:
        return None
    if value is True:
        return dict(defaults)
    if not isinstance(value, dict):
        raise _err(path, f"[measure] {where}: expected true, false or a table of options")
    check_keys(path, f"[measure] {where}", value, defaults)
    out = dict(defaults)
    for k, v in value.items():
        out[k] = checks[k](f"[measure] {where}.{k}", v)
    return out


def _choice(path, options):
    def check(where, v):
        if v not in options:
            raise _err(path, f"{where}: {v!r} is not one of {', '.join(options)}")
        return v
    return check


def _checks(path):
    """The option checkers of the [measure] tables."""
    def num(**kw):
        return lambda where, v: _number(path, where, v, **kw)

    def resolution(where, v):
        v = _number(path, where, v, integer=True)
        if not RESOLUTION_RANGE[0] <= v <= RESOLUTION_RANGE[1]:
            raise _err(path, f"{where}: {v} is outside the supported range "
                             f"{RESOLUTION_RANGE[0]}..{RESOLUTION_RANGE[1]}")
        return v

    def samples(where, v):
        v = _number(path, where, v, integer=True)
        if v < 0:
            raise _err(path, f"{where}: must be >= 0 (0: every patch), got {v}")
        return v
    return {"escape": {"method": _choice(path, ESCAPE_METHODS), "resolution": resolution,
                       "max_samples": samples, "patch_size_m": num(positive=True)},
            "irradiance": {"method": _choice(path, METHODS), "resolution": resolution},
            "photometry": {"c_step_deg": num(positive=True), "gamma_step_deg": num(positive=True),
                           "resolution": resolution, "symmetry": _choice(path, SYMMETRIES)}}


def _receivers(path, measure: dict, unit: str, checks: dict):
    """(receivers settings, irradiance options, points, normals), or four None without receivers."""
    irr = measure.get("irradiance", True)
    if "receivers" not in measure:
        if "irradiance" in measure:
            raise _err(path, "[measure] irradiance: needs receivers = \"POINTS.csv\"")
        return None, None, None, None
    rec = measure["receivers"]
    if not isinstance(rec, str) or Path(rec).suffix.lower() != ".csv":
        raise _err(path, f"[measure] receivers: expected a points .csv file name, got {rec!r}")
    if not isinstance(irr, dict) and irr is not True:
        raise _err(path, "[measure] irradiance: expected a table of options (method, resolution)")
    points, normals = read_points_csv(path.parent / rec, unit)
    digest = hashlib.sha256(np.ascontiguousarray(np.column_stack([points, normals])).tobytes())
    settings = {"file": rec, "count": int(len(points)), "sha256": digest.hexdigest()}
    return settings, _options(path, "irradiance", irr, IRRADIANCE_DEFAULTS, checks), points, normals


def _measure(path, measure: dict, unit: str) -> tuple[dict, np.ndarray | None, np.ndarray | None]:
    allowed = ("flux_lm", "flux_w", "escape", "receivers", "irradiance", "photometry", "tolerance")
    check_keys(path, "[measure]", measure, allowed)
    checks = _checks(path)
    if ("flux_lm" in measure) == ("flux_w" in measure):
        raise _err(path, "[measure]: give the lamp's flux as flux_lm or flux_w (one of them)")
    flux_key = "flux_lm" if "flux_lm" in measure else "flux_w"
    flux = float(_number(path, f"[measure] {flux_key}", measure[flux_key], positive=True))
    lo, hi = FLUX_RANGE
    if not lo <= flux <= hi:
        raise _err(path, f"[measure] {flux_key}: {flux:g} is outside {lo:g} .. {hi:g}, the range of fluxes "
                         f"the solver computes with")
    out = {"flux_unit": "lm" if flux_key == "flux_lm" else "W", "flux": flux}
    out["escape"] = _options(path, "escape", measure.get("escape", False), ESCAPE_DEFAULTS,
                             checks["escape"])
    out["receivers"], out["irradiance"], points, normals = _receivers(path, measure, unit,
                                                                      checks["irradiance"])
    out["photometry"] = _options(path, "photometry", measure.get("photometry", False),
                                 PHOTOMETRY_DEFAULTS, checks["photometry"])
    if out["photometry"] and not photometry_available():
        raise _err(path, "[measure] photometry: photometry is not available in this build")
    if out["photometry"]:
        opts = out["photometry"]
        try:
            check_steps(opts["c_step_deg"], opts["gamma_step_deg"], opts["symmetry"])
        except SolverError as exc:
            raise _err(path, f"[measure] photometry: {exc}") from None
    # the escape and irradiance commands' default (--tolerance 0.005), so that a variant computes
    # what those commands compute (photometry's too: its table resolution follows the tolerance)
    out["tolerance"] = DEFAULT_TOLERANCE
    if "tolerance" in measure:
        tol = float(_number(path, "[measure] tolerance", measure["tolerance"], positive=True))
        lo, hi = TOLERANCE_RANGE
        if not lo <= tol <= hi:
            raise _err(path, f"[measure] tolerance: {tol:g} is outside {lo:g} .. {hi:g} (a relative RMS "
                             f"error: 0.005 is 0.5 %)")
        out["tolerance"] = tol
    if not (out["escape"] or out["receivers"] or out["photometry"]):
        raise _err(path, "[measure]: nothing to measure; set escape = true, receivers = \"POINTS.csv\" "
                         "or photometry = true")
    return out, points, normals


def photometry_available() -> bool:
    """Whether this build has solves/photometry.py (the API imports it, so a build without it
    fails earlier; kept for the callers that ask)."""
    return importlib.util.find_spec(f"{__package__.rpartition('.')[0]}.solves.photometry") is not None



def load_sweep(path) -> Sweep:
    """Read and check a sweep file; raises SolverError (one line) for every mistake in it."""
    path = Path(path)
    doc = read_toml(path, "sweep file")
    check_keys(path, None, doc, ("unit", "lamp", "measure", "variant"))
    unit = doc.get("unit", "m")
    if unit not in UNITS:
        raise _err(path, f"unit {unit!r} is unknown; choose one of {', '.join(UNITS)}")
    lamp, measure = doc.get("lamp"), doc.get("measure")
    if not isinstance(lamp, dict) or not isinstance(measure, dict):
        raise _err(path, "needs a [lamp] and a [measure] table")
    check_keys(path, "[lamp]", lamp, ("generator", "meshes", "fixed", "vary"))
    tables = doc.get("variant", [])
    if not isinstance(tables, list):
        raise _err(path, "variant: expected [[variant]] tables")
    if ("generator" in lamp) == ("meshes" in lamp):
        raise _err(path, "[lamp]: give either generator = \"NAME\" or meshes = [\"LAMP.obj\", ...]")
    if "generator" in lamp:
        variants, names = _generator_variants(path, lamp, tables)
    else:
        if tables or "fixed" in lamp or "vary" in lamp:
            raise _err(path, "[lamp] meshes: fixed, vary and [[variant]] apply to a generator")
        variants, names = _mesh_variants(path, lamp, unit)
    settings, points, normals = _measure(path, measure, unit)
    width = max(2, len(str(len(variants))))
    for i, v in enumerate(variants):
        v.label = f"v{i + 1:0{width}d}"
        v.id = variant_id(v.lamp, settings)
    ids = [v.id for v in variants]
    if len(set(ids)) != len(ids):
        raise _err(path, "two variants are the same (same parameters)")
    varied = [k for k in names if len({repr(v.params.get(k)) for v in variants}) > 1]
    inputs = [path] + [path.parent / v.params["mesh"] for v in variants if "mesh" in v.params]
    if settings["receivers"]:
        inputs.append(path.parent / settings["receivers"]["file"])
    return Sweep(path, variants, names, varied, settings, points, normals, unit, tuple(inputs))


def variant_id(lamp: dict, measure: dict) -> str:
    """12 hex digits of the SHA-256 of the lamp (generator call, or mesh bytes and unit) and the
    measure settings (the receivers by the hash of their coordinates)."""
    lamp_key = dict(lamp)
    if "mesh_bytes" in lamp_key:
        lamp_key["mesh_bytes"] = hashlib.sha256(lamp_key["mesh_bytes"]).hexdigest()
    text = json.dumps({"format": SWEEP_FORMAT, "lamp": lamp_key, "measure": measure},
                      sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]
