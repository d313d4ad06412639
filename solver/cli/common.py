"""What every command shares: argument types, messages and progress, input loading, output checks.

Outputs are written only after the computation succeeded, all through temporary files in the
target folders, renamed at the end (api.write_files).
"""
from __future__ import annotations

import argparse
import math
import os
import re
import sys
import time
from pathlib import Path

from .. import api
from ..core.constants import TOLERANCE_RANGE
from ..core.errors import SolverError
from ..formats import output
from ..formats.meshio import UNITS, read_mesh_report
from ..formats.planview import MAX_LONG_SIDE, MIN_LONG_SIDE
from ..report.pictures import DEFAULT_LONG_SIDE_PX
from ..core.mesh import Mesh, orientation
from ..solves.direct import RESOLUTION_RANGE

MAX_EXR_SIDE = 16384
MAX_WORKERS = 256

class Terminated(BaseException):
    """SIGTERM arrived: unwind (terminating worker processes, deleting temporaries) and exit 143."""


class UsageError(Exception):
    """A command-line mistake found by argparse (reported like a SolverError)."""


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of usage + message
        raise UsageError(message)


# ---------------------------------------------------------------------------------------------
# argument types


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text}")
    return value


def resolution_arg(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    lo, hi = RESOLUTION_RANGE
    if not lo <= value <= hi:
        raise argparse.ArgumentTypeError(f"{value} is outside the supported range {lo}..{hi}")
    return value


def workers_arg(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 1 <= value <= MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"must be in 1..{MAX_WORKERS}, got {value}")
    return value


def nonneg_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def exr_size(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 1024x512, got {text!r}")
    w, h = int(m.group(1)), int(m.group(2))
    if not (1 <= w <= MAX_EXR_SIDE and 1 <= h <= MAX_EXR_SIDE):
        raise argparse.ArgumentTypeError(f"width and height must be in 1..{MAX_EXR_SIDE}, got {w}x{h}")
    return w, h


def picture_size_arg(text: str) -> int:
    """--png-size: the pictures' long side in pixels (formats/planview.py's range)."""
    lo, hi = MIN_LONG_SIDE, MAX_LONG_SIDE
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not lo <= value <= hi:
        raise argparse.ArgumentTypeError(f"the long side must be {lo}..{hi} pixels, got {value}")
    return value


def add_picture_size(p):
    p.add_argument("--png-size", type=picture_size_arg, default=DEFAULT_LONG_SIDE_PX, metavar="PX",
                   help=f"the pictures' long side in pixels (default {DEFAULT_LONG_SIDE_PX}; printed 190 mm long)")


def tolerance_arg(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    lo, hi = TOLERANCE_RANGE
    if not math.isfinite(value) or not lo <= value <= hi:
        raise argparse.ArgumentTypeError(f"must be a relative error between {lo:g} and {hi:g} "
                                         f"(0.005 = 0.5 %), got {text}")
    return value


def add_tolerance(p, default=0.005):
    """--tolerance REL: the target relative RMS error (accuracy/resolution.py). For the scene and
    photometry commands too: pass args.tolerance to accuracy/settings.resolve_accuracy (or
    accuracy.choose_resolution) and put its error_estimate in the summary."""
    p.add_argument("--tolerance", type=tolerance_arg, default=default, metavar="REL",
                   help=f"target relative RMS error of the results (default {default:g}): auto picks "
                        "the method and resolution that meet it at the least cost; --resolution "
                        "overrides it")


def add_common(p, methods, default_method):
    """Options of every command that reads one emitter."""
    p.add_argument("--emitter", required=True, metavar="LAMP.obj", help="emitting mesh (.obj, .ply, .stl or .3ds)")
    p.add_argument("--method", choices=methods, metavar="METHOD",
                   help=f"form factor method: {', '.join(methods)}")
    p.add_argument("--resolution", type=resolution_arg, metavar="N",
                   help=f"hemicube / image resolution in pixels ({RESOLUTION_RANGE[0]}..{RESOLUTION_RANGE[1]})")
    p.add_argument("--unit", choices=tuple(UNITS), default="m",
                   help="length unit of the mesh and point files (default m)")
    p.add_argument("--flip-normals", action="store_true",
                   help="reverse the emitter's triangle winding (normals pointing inward)")
    p.add_argument("--quiet", action="store_true", help="no progress or information on stderr")
    p.add_argument("--json", metavar="SUMMARY.json", help="write a JSON summary")
    p.set_defaults(method=default_method)

# messages and progress


class Console:
    def __init__(self, quiet: bool):
        self.quiet = quiet

    def info(self, msg: str):
        if not self.quiet:
            print(msg, file=sys.stderr, flush=True)

    @staticmethod
    def warn(msg: str):
        """One `warning: ...` line on stderr, with --quiet too: --quiet silences progress and
        information, never a warning about the numbers written."""
        print(f"warning: {' '.join(str(msg).split())}", file=sys.stderr, flush=True)

    def warn_decisions(self, decisions) -> None:
        """Each warning of a result's decisions (api.decision_warnings) as a `warning:` line."""
        for w in api.decision_warnings(decisions):
            self.warn(w)


class Progress:
    """Progress on stderr for runs longer than `delay` seconds: one updating line on a terminal,
    otherwise a line at most every `interval` seconds."""

    def __init__(self, label: str, quiet: bool, delay: float = 1.0, interval: float = 1.0):
        self.label, self.quiet, self.delay, self.interval = label, quiet, delay, interval
        self.t0 = time.perf_counter()
        self.last = -1e9
        self.tty = sys.stderr.isatty()
        self.shown = False

    def __call__(self, done, total) -> bool:
        if self.quiet:
            return True
        now = time.perf_counter()
        elapsed = now - self.t0
        if elapsed < self.delay or (now - self.last < (0.1 if self.tty else self.interval) and done < total):
            return True
        self.last = now
        frac = done / total if total else 1.0
        eta = f", about {elapsed * (1 - frac) / frac:.0f} s left" if 0 < frac < 1 else ""
        text = f"{self.label}: {done}/{total} ({100 * frac:.0f} %), {elapsed:.0f} s{eta}"
        if self.tty:
            print("\r" + text.ljust(72), end="", file=sys.stderr, flush=True)
        else:
            print(text, file=sys.stderr, flush=True)
        self.shown = True
        return True

    def finish(self):
        if self.shown and self.tty:
            print(file=sys.stderr, flush=True)
        self.shown = False


class StageProgress:
    """progress(stage, done, total) for the API's steps generators: a Progress per stage, labelled
    labels.get(stage, stage), started when the stage first reports (the API reports (stage, 0, N)
    as a stage starts); info(text) ends the current line first."""

    def __init__(self, quiet: bool, labels: dict | None = None, console: Console | None = None, **kw):
        self.quiet, self.labels, self.console, self.kw = quiet, labels or {}, console, kw
        self.stage, self.current = None, None

    def __call__(self, stage, done, total) -> bool:
        if stage != self.stage:
            self.finish()
            self.stage, self.current = stage, Progress(self.labels.get(stage, stage), self.quiet, **self.kw)
        return self.current(done, total)

    def info(self, msg: str) -> None:
        if self.current is not None:
            self.current.finish()
        if self.console is not None:
            self.console.info(msg)

    def finish(self) -> None:
        if self.current is not None:
            self.current.finish()


# ---------------------------------------------------------------------------------------------
# inputs


def check_output(path, kind: str, inputs) -> Path:
    """Fail early (before computing) for an output that could not be written: a name that is no
    file name (empty, ending in a separator, too long for its folder: formats/output.check_name),
    an existing folder, a parent that is a file, a folder that is not writable, an input. A missing
    folder is fine: it is created when the results are written, after the computation succeeded."""
    p = output.check_name(path, kind)
    if p.is_dir():
        raise SolverError(f"{kind} {p}: is a folder")
    _check_nearest_folder(f"{kind} {p}", p.parent)
    for src in inputs:
        if Path(src).resolve() == p.resolve():
            raise SolverError(f"{kind} {p} would overwrite the input {src}")
    return p


def check_out_folder(path) -> Path:
    """An output folder (scene, sweep), before computing: a non-empty name, not a file, its nearest
    existing parent a writable folder (the files the command writes into it are checked against
    its inputs by the command)."""
    text = os.fspath(path)
    if not text.strip():
        raise SolverError("--out: the folder name is empty (give a folder, e.g. --out results)")
    out = Path(text)
    if out.exists() and not out.is_dir():
        raise SolverError(f"--out {out}: is a file, not a folder")
    _check_nearest_folder(f"--out {out}", out)
    return out


def _check_nearest_folder(label: str, folder: Path) -> None:
    """folder, or its nearest existing parent (what a write would create the rest under), is a
    writable folder; else one SolverError starting with label."""
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise SolverError(f"{label}: {str(folder)!r} is a file, not a folder")
    if not os.access(folder, os.W_OK):
        raise SolverError(f"{label}: folder {str(folder)!r} is not writable")


def check_outputs(outputs: dict, inputs) -> None:
    seen = {}
    for kind, path in outputs.items():
        if path is None:
            continue
        p = check_output(path, kind, inputs)
        key = p.resolve()
        if key in seen:
            raise SolverError(f"{kind} and {seen[key]} are the same file {p}")
        seen[key] = kind


def flipped(mesh: Mesh) -> Mesh:
    uv = None if mesh.uv is None else mesh.uv[:, ::-1].copy()
    return Mesh(mesh.vertices, mesh.triangles[:, ::-1].copy(), uv, mesh.name)


def load_emitter(path, unit: str, flip: bool, console: Console) -> Mesh:
    mesh, report = read_mesh_report(path, unit)
    if report.changed:
        console.warn(f"emitter {path}: {report}")
    if flip:
        mesh = flipped(mesh)
    side = orientation(mesh)
    if side == "inward":
        if flip:
            raise SolverError(f"emitter normals point inward after --flip-normals ({path}); "
                              f"they were right before: drop --flip-normals")
        raise SolverError(f"emitter normals point inward ({path}); fix the mesh or pass --flip-normals")
    return mesh


def load_mesh(path, unit: str, what: str, console: Console) -> Mesh:
    mesh, report = read_mesh_report(path, unit)
    if report.changed:
        console.warn(f"{what} {path}: {report}")
    return mesh
