"""A photometric file a designer already has, written again (the photometry command's --from):
EULUMDAT -> IES LM-63-2019, IES -> EULUMDAT, and an EULUMDAT file with its ten direct ratios
filled in. The numbers of the datasheet (solves/datasheet.py) come from the same file.

* EULUMDAT -> EULUMDAT: the file's own bytes, only the ten direct-ratio lines (line 27 on, after
  the lamp sets) replaced by the computed ones (3 decimals, as formats/ldt.py writes them).
* Either -> the other: the full Type C table in cd (the stored planes mirrored by the file's
  symmetry: formats/ies.expand_ies, formats/ldt.expand_ldt) on C 0 ... 360 - dC and gamma
  0 ... 180, both evenly spaced as the writers need. A table whose angles are not (an IES file's
  0, 5, ..., 85, 87.5, 90 ... or a 0 ... 90 downlight) is resampled, linearly in C and gamma
  (solves/utilisation.PhotometricTable.intensity; zero beyond a range that stops short), on the
  largest step of STEPS_DEG that is no larger than its finest gap, and `decisions` says so.
  Symmetry: the file's (EULUMDAT Isym 3 and IES 90 ... 270, about C90-C270, as "none": the
  writers store it whole). The lamp flux: EULUMDAT the lamp sets' (intensities x conversion
  factor, as the reader scales them); IES lamps x lumens per lamp, and the luminaire's own flux
  for absolute photometry (then written as relative photometry of that flux).
* The luminous opening, in the frame the datasheet reads both formats in (docs/photometry_
  datasheet.md section 2): the EULUMDAT luminous length lies along C90-C270, its width along C0-C180
  (0: round); the IES length along C0, width along C90, a negative width and length meaning a
  round opening. An IES opening of another LM-63 shape (ellipsoid, horizontal cylinder, disk) goes
  to EULUMDAT as the rectangle of its absolute sizes, said in `decisions`.
"""
from __future__ import annotations

import datetime
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..core.errors import SolverError
from ..formats.ies import expand_ies, ies_symmetry, ies_text, read_ies
from ..formats.ldt import expand_ldt, ldt_text, read_ldt
from ..formats.meshio import read_bytes
from ..solves.utilisation import photometric_table, zonal_flux

STEPS_DEG = (0.1, 0.25, 0.5, 1.0, 2.0, 2.5, 5.0, 7.5, 10.0, 15.0, 22.5, 30.0, 45.0, 90.0)
LDT_SYMMETRY = {0: "none", 1: "rotational", 2: "bilateral", 3: "none", 4: "quadrant"}
FEET_M = 0.3048


class LuminaireFile(NamedTuple):
    path: Path
    kind: str                 # "ldt" or "ies"
    c_deg: np.ndarray         # (Nc,) 0 <= C < 360 as the file has them, mirrored out
    gamma_deg: np.ndarray     # (Ng,)
    intensity_cd: np.ndarray  # (Nc, Ng)
    symmetry: str             # none, quadrant, bilateral, rotational
    lamp_flux_lm: float
    opening_m: tuple          # (along C0, along C90, height) m; along C0 = 0 with `round`
    round: bool
    header: dict              # company, report, name, number, date, lamp, watts
    decisions: dict


def _ldt(path: Path) -> LuminaireFile:
    d = read_ldt(path)
    c, g, cd = expand_ldt(d)
    la, wa = d.dimensions_mm[3] / 1000.0, d.dimensions_mm[4] / 1000.0
    h = float(np.mean(d.dimensions_mm[5:9])) / 1000.0
    head = dict(zip(("company", "report", "name", "number", "file", "date"), d.header))
    head.update(lamp=d.lamp_sets[0]["type"] if d.lamp_sets else "", watts=sum(s["watts"] for s in d.lamp_sets))
    return LuminaireFile(path, "ldt", c, g, cd, LDT_SYMMETRY.get(d.isym, "none"), d.lamp_flux_lm,
                         (wa, la, h), wa == 0, head, {})


def _ies(path: Path) -> LuminaireFile:
    d = read_ies(path)
    c, g, cd = expand_ies(d)
    decisions = {}
    if d.lumens_per_lamp > 0:
        lamp = d.n_lamps * d.lumens_per_lamp
    else:
        lamp = float(zonal_flux(photometric_table(c, g, cd, 1.0, path.name)).luminaire_lm)
        decisions["lamp_flux"] = (f"absolute photometry: written as relative photometry of the luminaire's "
                                  f"own flux, {lamp:.1f} lm (LOR 100 %)")
    unit = FEET_M if d.units == 1 else 1.0
    w, ln, h = (float(v) * unit for v in (d.width, d.length, d.height))
    round_ = w < 0 and ln < 0 and h >= 0
    if not round_ and min(w, ln, h) < 0:
        decisions["luminous_area"] = (f"the IES opening (width {w:g}, length {ln:g}, height {h:g} m) is an "
                                      "LM-63 shape EULUMDAT has no field for: written as the rectangle of its sizes")
    kw = d.keywords
    head = {"company": kw.get("MANUFAC", ""), "report": kw.get("TEST", ""), "name": kw.get("LUMINAIRE", ""),
            "number": kw.get("LUMCAT", ""), "date": kw.get("ISSUEDATE", ""), "lamp": kw.get("LAMP", ""),
            "watts": float(d.input_watts)}
    sym = ies_symmetry(d)
    along_c0 = 0.0 if round_ else abs(ln)
    along_c90 = 0.5 * (abs(w) + abs(ln)) if round_ else abs(w)
    return LuminaireFile(path, "ies", c, g, cd, "none" if sym == "bilateral-c90" else sym, lamp,
                         (along_c0, along_c90, abs(h)), round_, head, decisions)


def read_luminaire(path) -> LuminaireFile:
    """An EULUMDAT (.ldt) or IES (.ies) file's table, lamp flux, opening and header."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".ldt":
        return _ldt(p)
    if suffix == ".ies":
        return _ies(p)
    raise SolverError(f"{p}: a photometric file must end in .ldt (EULUMDAT) or .ies (IES LM-63)")


def _even(angles, span: float, closed: bool):
    """(angles, resampled?): evenly spaced from 0 over span (closed: span included, else the last
    one a step short of it), the file's own when they already are."""
    a = np.asarray(angles, float)
    if len(a) > 1:
        d = np.diff(a)
        k = span / d[0]
        if (a[0] == 0 and np.allclose(d, d[0], rtol=0, atol=1e-6) and abs(k - round(k)) < 1e-6
                and abs(a[-1] + (0.0 if closed else d[0]) - span) < 1e-6):
            return a, False
        finest = float(d.min())
    else:
        finest = 15.0  # one plane: rotational
    fits = [s for s in STEPS_DEG if s <= finest + 1e-9 and abs(span / s - round(span / s)) < 1e-9]
    step = fits[-1] if fits else STEPS_DEG[0]
    n = int(round(span / step))
    return np.arange(n + (1 if closed else 0)) * step, True


def even_table(lf: LuminaireFile) -> LuminaireFile:
    """The table on C 0 ... 360 - dC and gamma 0 ... 180, evenly spaced (module docstring)."""
    c, rc = _even(lf.c_deg, 360.0, closed=False)
    g, rg = _even(lf.gamma_deg, 180.0, closed=True)
    if not (rc or rg):
        return lf
    table = photometric_table(lf.c_deg, lf.gamma_deg, lf.intensity_cd, lf.lamp_flux_lm, lf.path.name)
    cd = table.intensity(*np.meshgrid(c, g, indexing="ij"))
    sym = lf.symmetry
    if (sym == "quadrant" and not np.isclose(c, 90.0).any()) or (sym == "bilateral" and not np.isclose(c, 180.0).any()):
        sym = "none"
    note = (f"the file's angles (C {len(lf.c_deg)}, gamma {len(lf.gamma_deg)} values, {lf.gamma_deg[0]:g} ... "
            f"{lf.gamma_deg[-1]:g} degrees) are not evenly spaced over the full range: resampled linearly to C "
            f"every {c[1] - c[0]:g} and gamma every {g[1] - g[0]:g} degrees")
    return lf._replace(c_deg=c, gamma_deg=g, intensity_cd=cd, symmetry=sym,
                       decisions={**lf.decisions, "resampled": note})


def _nonempty(text, default: str) -> str:
    return str(text).strip() or default


def ies_text_of(lf: LuminaireFile) -> str:
    """The table as an IES LM-63-2019 file (relative photometry of its lamp flux, one lamp)."""
    ev = even_table(lf)
    h, src = lf.header, lf.path.name
    keywords = {"TEST": _nonempty(h.get("report"), f"converted from {src}"),
                "TESTLAB": f"converted from {src} by hemilux (no laboratory)",
                "ISSUEDATE": _nonempty(h.get("date"), datetime.date.today().isoformat()),
                "MANUFAC": _nonempty(h.get("company"), "unknown"),
                "LUMCAT": _nonempty(h.get("number"), Path(src).stem), "LUMINAIRE": _nonempty(h.get("name"), src),
                "LAMP": _nonempty(h.get("lamp"), "as in the source file"),
                "OTHER": f"converted from {src} by hemilux" + (f"; {ev.decisions['resampled']}"
                                                             if "resampled" in ev.decisions else "")}
    x, y, z = lf.opening_m
    size = (-y, -y, z) if lf.round else (x, y, z)  # ies_text: (length along C0, width along C90, height)
    return ies_text(ev.c_deg, ev.gamma_deg, ev.intensity_cd, ev.symmetry, keywords=keywords, size_m=size,
                    lumens_per_lamp=lf.lamp_flux_lm, input_watts=float(h.get("watts") or 0.0))


def ldt_text_of(lf: LuminaireFile, *, direct_ratios, lor_pct: float, dff_pct: float, file_name: str) -> str:
    """The table as an EULUMDAT file with these direct ratios, LORL and DFF (from the datasheet)."""
    ev = even_table(lf)
    h = lf.header
    x, y, z = lf.opening_m
    # ldt_text writes size_m[0] as the (luminous) length and size_m[1] as the width: the EULUMDAT
    # length lies along C90 (module docstring), a round opening has width 0
    size = (y, 0.0, z) if lf.round else (y, x, z)
    return ldt_text(ev.c_deg, ev.gamma_deg, ev.intensity_cd, ev.symmetry, lamp_flux_lm=lf.lamp_flux_lm,
                    lorl_pct=lor_pct, dff_pct=dff_pct, size_m=size, company=_nonempty(h.get("company"), "unknown"),
                    report=f"converted from {lf.path.name} by hemilux", name=_nonempty(h.get("name"), lf.path.stem),
                    number=str(h.get("number", "")), file_name=Path(file_name).name[:8],
                    date=_nonempty(h.get("date"), datetime.date.today().isoformat()),
                    lamp_type=_nonempty(h.get("lamp"), "as in the source file"), lamp_watts=float(h.get("watts") or 0.0),
                    direct_ratios=direct_ratios)


def ldt_with_direct_ratios(path, direct_ratios) -> bytes:
    """The EULUMDAT file's own bytes with its ten direct-ratio lines replaced (None: left as they
    are); every other byte, line ends included, unchanged."""
    raw = read_bytes(path)
    data = read_ldt(path)  # checks the file and counts its lamp sets
    if direct_ratios is None:
        return raw
    v = [float(x) for x in direct_ratios]
    if len(v) != 10 or not all(0.0 <= x <= 1.0 for x in v):
        raise SolverError(f"direct ratios: ten numbers in 0 ... 1, got {v}")
    sep = b"\r\n" if b"\r\n" in raw else (b"\n" if b"\n" in raw else b"\r")
    lines = raw.split(sep)
    at = 26 + 6 * len(data.lamp_sets)
    for k, x in enumerate(v):
        lines[at + k] = f"{x:.3f}".encode("ascii")
    return sep.join(lines)
