"""The pictures of computed results: a plan view per receiver (per facing direction when it has
no single view, as a ring of walls has none), a value chart per grid, and their file writers.
numpy only (formats/planview.py draws them), so they run inside Blender too.

Which pictures a receiver gets depends on its geometry only, so the file names are known before
anything is computed (an output path is checked first, as every output is):

* a surface that faces one way (at least 95 % of its area in one facing group, below) gets one
  plan view of it all, "<name>.png", in plan or in its own plane (planview.choose_view);
* otherwise each facing group holding at least 5 % of the area gets its own, "<name>-facing+x.png"
  ("-facing-y", ... along a world axis; "-facing-az135" for a wall facing azimuth 135 degrees,
  counterclockwise from +x; "-part3" otherwise), seen from the side it faces, each on its own
  colour scale (its own range, as its title's min / max: one scale for a box room's six faces
  would spend the walls' whole picture on one colour under a ceiling's hot spot; a scale given,
  as the add-on's fixed scale, is every part's); the rest (a desk top's thin edges) is left out
  and said so;
* a surface turning more than MAX_PARTS ways (a sphere, a lamp) gets none: a plan view cannot
  show it (the add-on then keeps its UV lightmap preview).

Facing groups: the patch with the largest area (the lowest index among equals) seeds a group
of every patch whose normal lies within PART_CONE_DEG of the group's area-weighted mean normal
(the mean recomputed twice); the next group starts from what is left. Walls meeting at right
angles, a floor and a ceiling, the top and the underside of a desk fall into separate groups.
"""
from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..core.errors import SolverError
from ..formats import planview

PART_CONE_DEG = 30.0     # a facing group: normals within this of its mean normal
WHOLE_SHARE = 0.95       # one group holding this share of the area: one picture of it all
MIN_PART_SHARE = 0.05    # a group smaller than this share of the area gets no picture
MAX_PARTS = 8            # more groups than this: a curved surface, no plan view
CURVED_SHARE = 0.8       # ... or its groups of MIN_PART_SHARE or more hold less than this: curved
AXIS_COS = np.cos(np.radians(10.0))  # a mean normal this near a world axis is named after it
LEVEL_COS = np.cos(np.radians(80.0))  # a mean normal this near horizontal is named by its azimuth
DEFAULT_LONG_SIDE_PX = 1200


class Part(NamedTuple):
    """One picture of a receiver: the file name's suffix ("" for the whole receiver), the title's
    name and the patches it shows (None: all)."""
    suffix: str
    title: str
    mask: np.ndarray | None


class Plan(NamedTuple):
    """The pictures a receiver gets (none for a curved one) and what is left out, in words."""
    parts: tuple
    note: str | None


def patch_geometry(corners) -> tuple[np.ndarray, np.ndarray]:
    """(unit normals (P, 3), areas (P,) m2) of triangles (P, 3, 3); zero-area ones get normal 0."""
    c = np.asarray(corners, np.float64)
    cross = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    a2 = np.linalg.norm(cross, axis=1)
    return np.divide(cross, a2[:, None], out=np.zeros_like(cross), where=a2[:, None] > 0), a2 / 2


def facing_groups(normals, areas) -> list[np.ndarray]:
    """Boolean masks of the facing groups (module docstring), largest seed first."""
    left = np.asarray(areas) > 0
    cone = np.cos(np.radians(PART_CONE_DEG))
    groups = []
    while left.any():
        seed = normals[int(np.argmax(np.where(left, areas, -1.0)))]
        for _ in range(3):
            member = left & (normals @ seed >= cone)
            mean = (normals[member] * areas[member, None]).sum(0)
            if np.linalg.norm(mean) > 0:
                seed = mean / np.linalg.norm(mean)
        member = left & (normals @ seed >= cone)
        if not member.any():  # the mean drifted off every patch: take the seed patch alone
            member = np.zeros_like(left)
            member[int(np.argmax(np.where(left, areas, -1.0)))] = True
        groups.append(member)
        left &= ~member
    return groups


def facing_label(n) -> str:
    """'+x', '-z' along a world axis; 'az135' for a horizontal-facing direction; '' otherwise."""
    n = np.asarray(n, np.float64) / np.linalg.norm(n)
    k = int(np.argmax(np.abs(n)))
    if abs(n[k]) >= AXIS_COS:
        return ("+" if n[k] > 0 else "-") + "xyz"[k]
    if abs(n[2]) <= LEVEL_COS:
        return f"az{int(round(np.degrees(np.arctan2(n[1], n[0])))) % 360}"
    return ""


def receiver_plan(name: str, corners) -> Plan:
    """The pictures receiver `name` gets, from its patch corners (P, 3, 3) alone."""
    normals, areas = patch_geometry(corners)
    total = float(areas.sum())
    if not total > 0:
        return Plan((), f"{name}: every patch has zero area")
    groups = facing_groups(normals, areas)
    shares = [float(areas[g].sum()) / total for g in groups]
    if shares[0] >= WHOLE_SHARE:
        return Plan((Part("", name, None),), None)
    big = [(g, s) for g, s in zip(groups, shares) if s >= MIN_PART_SHARE]
    if len(big) > MAX_PARTS or sum(s for _, s in big) < CURVED_SHARE:
        return Plan((), f"{name}: no plan view, its faces turn {len(groups)} ways (a curved surface)")
    parts, used = [], set()
    for k, (g, _) in enumerate(big, start=1):
        mean = (normals[g] * areas[g, None]).sum(0)
        label = facing_label(mean)
        suffix = f"-facing{label}" if label else f"-part{k}"
        while suffix in used:
            suffix += f"_{k}"
        used.add(suffix)
        words = f"facing {label}" if label and not label.startswith("az") else \
            (f"facing azimuth {label[2:]} deg" if label else f"part {k}")
        parts.append(Part(suffix, f"{name} ({words})", g))
    rest = 1.0 - sum(s for _, s in big)
    note = None if rest < 1e-9 else (f"{name}: one picture per facing direction; the {100 * rest:.1f} % "
                                     "of its area facing other ways is in none")
    return Plan(tuple(parts), note)


class Drawn(NamedTuple):
    suffix: str
    picture: planview.Picture


def receiver_pictures(name: str, corners, values, *, unit: str, long_side_px: int = DEFAULT_LONG_SIDE_PX,
                      scale=None, scale_type: str = "LINEAR", colour_map: str = "RAINBOW",
                      info=None) -> list[Drawn]:
    """The plan views of a receiver (receiver_plan) with its patch values (P,), each a Drawn
    (file suffix, planview.Picture). scale: the colours' (low, high) of every part, None: each
    part's own range. info(text): what is left out and why."""
    info = info or (lambda text: None)
    corners, values = np.asarray(corners, np.float64), np.asarray(values, np.float64)
    if len(corners) != len(values):
        raise SolverError(f"{name}: {len(values)} values for {len(corners)} patches")
    plan = receiver_plan(name, corners)
    if plan.note:
        info(plan.note)
    out = []
    for part in plan.parts:
        sel = slice(None) if part.mask is None else part.mask
        try:
            pic = planview.plan_view_png(None, corners[sel], values[sel], title_name=part.title, unit=unit,
                                         long_side_px=long_side_px, scale=scale, scale_type=scale_type,
                                         colour_map=colour_map)
        except SolverError as exc:  # a view that cannot be drawn (seen edge-on): said, not fatal
            info(f"{part.title}: no plan view ({exc})")
            continue
        out.append(Drawn(part.suffix, pic))
    return out


def grid_picture(name: str, points, values, *, normals=None, unit: str,
                 long_side_px: int = DEFAULT_LONG_SIDE_PX, scale=None, scale_type: str = "LINEAR",
                 colour_map: str = "RAINBOW", info=None) -> planview.Picture | None:
    """The value chart of a grid (planview.value_chart_png), None when it cannot be drawn (said)."""
    try:
        return planview.value_chart_png(None, points, values, normals=normals, title_name=name, unit=unit,
                                        long_side_px=long_side_px, scale=scale, scale_type=scale_type,
                                        colour_map=colour_map)
    except SolverError as exc:
        (info or (lambda text: None))(f"{name}: no value chart ({exc})")
        return None


def picture_path(base, suffix: str, ext: str = ".png") -> str:
    """base "out/Walls" + suffix "-facing+x" -> "out/Walls-facing+x.png"."""
    return f"{base}{suffix}{ext}"


def picture_writer(pic: planview.Picture, pdf: bool = False):
    """A writer(tmp) of the picture's file: PNG (its print resolution stored), or a one-page A4
    PDF; the bytes are made before anything is written."""
    data = picture_data(pic, pdf)
    return lambda tmp: Path(tmp).write_bytes(data)


def picture_data(pic: planview.Picture, pdf: bool = False) -> bytes:
    """The bytes of the picture's file (picture_writer's)."""
    return planview.picture_bytes(pic, pdf=pdf)


def check_long_side(value) -> int:
    """The long side in pixels, checked (planview's range); SolverError otherwise."""
    lo, hi = planview.MIN_LONG_SIDE, planview.MAX_LONG_SIDE
    try:
        px = int(value)
    except (TypeError, ValueError):
        raise SolverError(f"picture size {value!r}: give the long side in pixels, {lo}..{hi}") from None
    if px != value or not lo <= px <= hi:
        raise SolverError(f"picture size {value!r}: the long side must be {lo}..{hi} pixels")
    return px
