"""False colour: scales, colour maps, legends and the UV lightmap preview. numpy only, no bpy.

Colour maps are tables of sRGB control points (solver/formats/planview.py's, one copy),
interpolated linearly. Blender's colour attributes hold linear colour, so `to_linear` converts
before they are written; the PNG holds sRGB as it is. The plan views and value charts written next
to the .blend are planview's (addon/results.py); preview_image is the UV lightmap preview of a
curved receiver, which has no plan view.
"""
from __future__ import annotations

import numpy as np

from ..solver import SolverError
from ..solver.formats import planview
from ..solver.formats.png import png_bytes

# name: (label, description, sRGB control points from low to high); the control points are the
# plan views' (solver/formats/planview.py), so that the pictures match the viewport
_TEXT = {
    "RAINBOW": ("Rainbow", "Blue, cyan, green, yellow, red: the classic illuminance false colour"),
    "VIRIDIS": ("Viridis", "Perceptually uniform, readable in grey and by colour-blind viewers"),
    "INFERNO": ("Inferno", "Perceptually uniform, black through red to yellow"),
    "GREY": ("Grey", "Black to white"),
}
COLOUR_MAPS = {name: (*_TEXT[name], points) for name, points in planview.COLOUR_MAPS.items()}
NO_DATA_SRGB = (0.25, 0.25, 0.25)  # lightmap texels that no patch covers
LOG_DECADES = 3.0                  # an automatic log scale spans at most 3 decades below the maximum


def scale_range(values, mode: str = "AUTO", lo: float = 0.0, hi: float = 1.0,
                kind: str = "LINEAR") -> tuple[float, float]:
    """The (low, high) ends of the colour scale.

    AUTO: the data's minimum and maximum (for LOG, the smallest positive value, at most
    LOG_DECADES decades below the maximum). FIXED: lo and hi as given, checked.
    """
    if mode == "FIXED":
        lo, hi = float(lo), float(hi)
        if not hi > lo:
            raise SolverError(f"colour scale: the maximum ({hi:g}) must be above the minimum ({lo:g})")
        if kind == "LOG" and lo <= 0:
            raise SolverError(f"colour scale: a log scale needs a positive minimum, got {lo:g}")
        return lo, hi
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if kind == "LOG":
        v = v[v > 0]
        if v.size == 0:
            return 1e-3, 1.0
        hi = float(v.max())
        lo = max(float(v.min()), hi * 10.0 ** -LOG_DECADES)
        return (lo, hi) if hi > lo else (hi / 10.0, hi)
    if v.size == 0:
        return 0.0, 1.0
    lo, hi = float(v.min()), float(v.max())
    if hi > lo:
        return lo, hi
    pad = abs(hi) * 0.05 or 1.0  # a uniform field: centre it in the scale
    return lo - pad, hi + pad


def normalise(values, lo: float, hi: float, kind: str = "LINEAR") -> np.ndarray:
    """Values mapped to 0..1 on the scale, clipped; NaN stays NaN."""
    v = np.asarray(values, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        if kind == "LOG":
            t = np.log(np.maximum(v, lo) / lo) / np.log(hi / lo)
        else:
            t = (v - lo) / (hi - lo)
    return np.clip(t, 0.0, 1.0)


def colour_map(t, name: str = "RAINBOW") -> np.ndarray:
    """(N, 3) sRGB colours in 0..1 for t in 0..1; NaN gives NO_DATA_SRGB."""
    pts = np.asarray(COLOUR_MAPS[name][2], dtype=np.float64)
    t = np.asarray(t, dtype=np.float64).ravel()
    x = np.linspace(0.0, 1.0, len(pts))
    good = np.isfinite(t)
    out = np.empty((t.size, 3))
    out[:] = NO_DATA_SRGB
    for c in range(3):
        out[good, c] = np.interp(t[good], x, pts[:, c])
    return out


def to_linear(srgb) -> np.ndarray:
    """sRGB (0..1) to linear, the IEC 61966-2-1 curve."""
    s = np.asarray(srgb, dtype=np.float64)
    return np.where(s <= 0.04045, s / 12.92, ((s + 0.055) / 1.055) ** 2.4)


def legend_ticks(lo: float, hi: float, kind: str = "LINEAR", n: int = 6) -> np.ndarray:
    """n values from hi down to lo, evenly spaced on the scale."""
    s = np.linspace(1.0, 0.0, n)
    if kind == "LOG":
        return lo * (hi / lo) ** s
    return lo + (hi - lo) * s


def format_value(v: float) -> str:
    """A short label: 1234 -> '1234', 56.78 -> '56.8', 0.01234 -> '0.0123'."""
    a = abs(v)
    if a >= 1e5 or (0 < a < 1e-3):
        return f"{v:.2e}"
    if a >= 100:
        return f"{v:.0f}"
    if a >= 10:
        return f"{v:.1f}"
    if a >= 1:
        return f"{v:.2f}"
    return f"{v:.3g}"


# --- PNG preview ------------------------------------------------------------------------------

def write_png(path, rgb) -> None:
    """Write an (H, W, 3) uint8 array as an 8-bit RGB PNG (solver/formats/png.py: deterministic,
    the same bytes on every Blender version)."""
    with open(path, "wb") as f:
        f.write(png_bytes(np.ascontiguousarray(rgb, dtype=np.uint8)))


# 5x7 glyphs for the legend's labels, one string of 7 rows of 5 columns per character.
_GLYPHS = {
    "0": "01110100011001110101110011000101110", "1": "00100011000010000100001000010001110",
    "2": "01110100010000100010001000100011111", "3": "11111000100010000010000011000101110",
    "4": "00010001100101010010111110001000010", "5": "11111100001111000001000011000101110",
    "6": "00110010001000011110100011000101110", "7": "11111000010001000100010000100001000",
    "8": "01110100011000101110100011000101110", "9": "01110100011000101111000010001001100",
    ".": "00000000000000000000000000110001100", "-": "00000000000000011111000000000000000",
    "+": "00000001000010011111001000010000000", "e": "00000000000111010001111111000001110",
    "l": "01100001000010000100001000010001110", "u": "00000000001000110001100011001101101",
    "x": "00000000001000101010001000101010001", "W": "10001100011000110101101011010101010",
    "/": "00000000010001000100010001000000000", "m": "00000000001101010101101011000110001",
    " ": "0" * 35,
}


def _text(s: str, scale: int) -> np.ndarray:
    """A boolean (7*scale, 6*len*scale) bitmap of the string (unknown characters left blank)."""
    cols = [np.array([int(b) for b in _GLYPHS.get(ch, _GLYPHS[" "])], bool).reshape(7, 5) for ch in s]
    bm = np.zeros((7, 6 * max(len(s), 1)), bool)
    for i, g in enumerate(cols):
        bm[:, 6 * i:6 * i + 5] = g
    return np.kron(bm, np.ones((scale, scale), bool))


def preview_image(lightmap, lo: float, hi: float, kind: str, cmap: str, unit: str) -> np.ndarray:
    """(H', W', 3) uint8: the lightmap in false colour (row 0 at the top, NaN as no data) with a
    legend on its right: the colour bar from hi (top) to lo and labelled ticks, the unit above."""
    lm = np.asarray(lightmap, dtype=np.float64)
    h, w = lm.shape
    t = normalise(lm, lo, hi, kind)
    img = (colour_map(t, cmap).reshape(h, w, 3) * 255 + 0.5).astype(np.uint8)

    s = max(1, min(h, w) // 256 + 1) if max(h, w) >= 256 else 1
    m, bar_w, gap = 6 * s, 14 * s, 4 * s
    ticks = legend_ticks(lo, hi, kind)
    labels = [format_value(v) for v in ticks]
    label_w = max(len(x) for x in labels + [unit]) * 6 * s
    canvas_h = max(h, 7 * s * 2 * len(ticks) + 4 * m)
    canvas = np.full((canvas_h, w + m + bar_w + gap + label_w + m, 3), 255, np.uint8)
    canvas[:h, :w] = img

    x0 = w + m
    top, bottom = m + 7 * s + m, canvas_h - m - 4 * s
    ramp = np.linspace(1.0, 0.0, bottom - top)
    canvas[top:bottom, x0:x0 + bar_w] = (colour_map(ramp, cmap)[:, None, :] * 255 + 0.5).astype(np.uint8)

    def stamp(text: str, x: int, y: int) -> None:
        bm = _text(text, s)
        y = int(np.clip(y, 0, canvas_h - bm.shape[0]))
        region = canvas[y:y + bm.shape[0], x:x + bm.shape[1]]
        region[bm[:, :region.shape[1]]] = 0

    stamp(unit, x0, m // 2)
    for k, text in enumerate(labels):
        y = top + round(k * (bottom - top - 1) / (len(labels) - 1))
        canvas[y, x0 + bar_w:x0 + bar_w + gap // 2] = 0  # tick mark
        stamp(text, x0 + bar_w + gap, y - 7 * s // 2)
    return canvas
