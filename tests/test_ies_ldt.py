"""IES LM-63 and EULUMDAT files: written, read back (own readers), read by Radiance's ies2rad.

The table is a linear test distribution (smooth, asymmetric, every term distinguishable),
I = 1000 + 600 sin g cos C + 300 sin g sin C + 400 cos g (C0 = +x, C90 = +y, gamma 0 = nadir), plus
150 sin^2 g cos 2C so that the quadrant-symmetric version is not rotational; a mirrored or rotated
read shows up as an error of hundreds of cd. Tolerances: the IES writer keeps
7 significant digits and the LDT writer 6 (relative rounding <= 5e-7 and 5e-6), ies2rad prints 6
(.dat values = cd / 179 [RAD]; a 6-digit mantissa 1.00000 ... 9.99999 rounds by <= 5e-6):
2e-6, 1e-5 and 5e-6 relative below.
"""
from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from solver import SolverError
from solver.formats.ies import expand_ies, ies_symmetry, ies_text, parse_ies, read_ies
from solver.formats.ldt import expand_ldt, ldt_text, parse_ldt, stored_planes
from solver.solves.photometry import flux_integral, symmetrise

C = np.arange(0, 360, 30.0)
G = np.arange(0, 181, 10.0)
KW = {"TEST": "hemilux test", "TESTLAB": "hemilux", "ISSUEDATE": "2026-12-15", "MANUFAC": "nobody"}
SYMS = ("none", "bilateral", "quadrant", "rotational")


def linear_table():
    cc, gg = np.meshgrid(np.radians(C), np.radians(G), indexing="ij")
    return (1000 + 600 * np.sin(gg) * np.cos(cc) + 300 * np.sin(gg) * np.sin(cc) + 400 * np.cos(gg)
            + 150 * np.sin(gg) ** 2 * np.cos(2 * cc))  # survives the quadrant average, not the rotational


def _full(c, table):
    """A table read back on its own C list, put on the C grid (rotational: one plane for all)."""
    if len(c) == 1:
        return np.repeat(table, len(C), axis=0)
    assert np.allclose(c, C)
    return table


@pytest.mark.parametrize("sym", SYMS)
def test_ies_round_trip(sym):
    table = symmetrise(linear_table(), C, sym)
    text = ies_text(C, G, table, sym, keywords=KW, size_m=(0.1, 0.05, 0.02))
    assert text.startswith("IES:LM-63-2019\r\n") and "\r\nTILT=NONE\r\n" in text
    assert all(len(line) <= 80 for line in text.split("\r\n"))
    data = parse_ies(text)
    assert ies_symmetry(data) == sym
    assert data.lumens_per_lamp == -1 and data.units == 2 and data.photometric_type == 1
    assert (data.length, data.width, data.height) == (0.1, 0.05, 0.02)  # length along C0 = x
    assert data.keywords["MANUFAC"] == "nobody"
    c, g, cd = expand_ies(data)
    np.testing.assert_allclose(_full(c, cd), table, rtol=2e-6)
    np.testing.assert_allclose(g, G)


def test_ies_keywords_required_and_continued():
    with pytest.raises(SolverError, match=r"\[TESTLAB\]"):
        ies_text(C, G, linear_table(), "none", keywords={"TEST": "a", "ISSUEDATE": "b", "MANUFAC": "c"})
    long = "word " * 40
    text = ies_text(C, G, linear_table(), "none", keywords={**KW, "OTHER": long})
    assert "[MORE]" in text
    assert parse_ies(text).keywords["OTHER"] == long.strip()


def test_ies_reads_other_files():
    """A hand-written LM-63-2002 file in the style of others' files: commas and line breaks as
    delimiters, TILT=INCLUDE data, a multiplier, a ballast factor, [MORE], the 90-270 set."""
    text = ("IESNA:LM-63-2002\n[TEST] 123\n[MANUFAC] ACME\n[MORE] LIGHTING\nTILT=INCLUDE\n1\n3\n0 45 90\n"
            "1 0.9 0.8\n2,1000,2.0,3,3,1,1,0.5,1.0,0.0\n0.5,1,40\n0 45 90\n90 180\n270\n"
            "10 20 30\n40 50 60\n70 80 90\n")
    d = parse_ies(text)
    assert d.keywords["MANUFAC"] == "ACME LIGHTING" and d.tilt == "INCLUDE"
    assert ies_symmetry(d) == "bilateral-c90"
    np.testing.assert_allclose(d.intensity_cd, np.arange(10, 91, 10).reshape(3, 3) * 2.0 * 0.5)
    c, g, cd = expand_ies(d)
    np.testing.assert_allclose(c, [0, 90, 180, 270])  # C0 = mirror of C180 about C90-C270
    np.testing.assert_allclose(cd[0], cd[2])
    with pytest.raises(SolverError, match="TILT"):
        parse_ies("IESNA:LM-63-2002\n[TEST] x\n1 2 3\n")
    with pytest.raises(SolverError, match="expected"):
        parse_ies("IESNA:LM-63-2002\nTILT=NONE\n1 -1 1 3 1 1 2 0 0 0\n1 1 0\n0 45 90\n0\n1 2\n")


@pytest.mark.parametrize("sym", SYMS)
def test_ldt_round_trip(sym):
    table = symmetrise(linear_table(), C, sym)
    flux = flux_integral(G, table)
    text = ldt_text(C, G, table, sym, lamp_flux_lm=2.0 * flux, lorl_pct=50.0, dff_pct=60.0,
                    size_m=(0.1, 0.05, 0.02), name="test")
    d = parse_ldt(text)
    assert d.isym == {"none": 0, "rotational": 1, "bilateral": 2, "quadrant": 4}[sym]
    assert d.cd_klm.shape == (len(stored_planes(12, d.isym)), len(G))
    assert d.dimensions_mm[:3] == [100.0, 50.0, 20.0]
    c, g, cd = expand_ldt(d)
    np.testing.assert_allclose(cd, table, rtol=1e-5)
    # cd/klm integrate to 10 x LORL lumens (EULUMDAT: the values are cd/klm of the lamps' flux)
    assert abs(flux_integral(g, cd * 1000.0 / d.lamp_flux_lm) / (10 * d.lorl) - 1) < 1e-5


def test_ldt_reads_isym3_and_commas():
    # symmetric about C90-C270: I(C) = I(180 - C); stored C270 ... C90 (wrapping)
    table = 0.5 * (linear_table() + linear_table()[np.rint(((180 - C) % 360) / 30).astype(int) % 12])
    text = ldt_text(C, G, table, "none", lamp_flux_lm=1000.0, lorl_pct=100, dff_pct=50)
    lines = text.split("\r\n")
    lines[2] = "3"
    start = 26 + 6 + 10 + 12 + 19
    vals = [f"{v:.6g}".replace(".", ",") for i in stored_planes(12, 3) for v in table[i]]
    text3 = "\r\n".join(lines[:start] + vals) + "\r\n"
    c, g, cd = expand_ldt(parse_ldt(text3))
    np.testing.assert_allclose(cd, table, rtol=1e-5)


def _ies2rad():
    pr = pytest.importorskip("pyradiance", reason="pyradiance==1.3.1 (requirements.txt) carries ies2rad")
    root = Path(pr.__file__).parent
    exe = root / "bin" / "ies2rad"
    if not exe.exists():
        pytest.fail(f"pyradiance has no ies2rad binary at {exe}")
    return exe, root / "lib"


def _read_dat(path):
    """Radiance .dat: dimensions, then per dimension 'first last count' (or '0 0 N' + list), values."""
    tok = Path(path).read_text().split()
    ndim, pos, axes = int(tok[0]), 1, []
    for _ in range(ndim):
        a, b, n = float(tok[pos]), float(tok[pos + 1]), int(tok[pos + 2])
        pos += 3
        if a == 0 and b == 0:
            axes.append(np.array(tok[pos:pos + n], float))
            pos += n
        else:
            axes.append(np.linspace(a, b, n))
    vals = np.array(tok[pos:], float)
    return axes, vals.reshape([len(a) for a in axes])


@pytest.mark.parametrize("sym", SYMS)
def test_ies2rad_reads_our_file(sym, tmp_path):
    exe, lib = _ies2rad()
    table = symmetrise(linear_table(), C, sym)
    ies = tmp_path / "lamp.ies"
    ies.write_bytes(ies_text(C, G, table, sym, keywords=KW, size_m=(0.1, 0.05, 0.02)).encode())
    env = dict(os.environ, RAYPATH=str(lib))
    run = subprocess.run([str(exe), "-dm", "-t", "default", "-o", str(tmp_path / "lamp"), str(ies)],
                         env=env, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    rad = (tmp_path / "lamp.rad").read_text()
    axes, dat = _read_dat(tmp_path / "lamp.dat")
    cd = dat * 179.0  # ies2rad writes candela / 179 [RAD]
    if sym == "rotational":
        assert len(axes) == 1 and "src_theta" in rad
        np.testing.assert_allclose(cd, table[0], rtol=5e-6)
        return
    c_axis, g_axis = axes
    np.testing.assert_allclose(g_axis, G)
    span = {"none": 360, "bilateral": 180, "quadrant": 90}[sym]
    assert c_axis[-1] == span and {"none": "src_phi ", "bilateral": "src_phi2", "quadrant": "src_phi4"}[sym] in rad
    idx = np.rint(c_axis / 30).astype(int) % 12
    np.testing.assert_allclose(cd, table[idx], rtol=5e-6)


def test_photometry_table_to_files_and_back(tmp_path):
    """A computed table (a small box lamp) through both writers and readers."""
    from solver import mesh_from_arrays
    from solver.solves.photometry import compute_photometry
    v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * [0.03, 0.01, 0.005]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    t = np.array([tri for a, b, c, d in quads for tri in ((a, b, c), (a, c, d))])
    lamp = mesh_from_arrays(v, t)[0]
    r = compute_photometry(lamp, flux_lm=800.0, c_step_deg=15, gamma_step_deg=7.5, resolution=32)
    ies = ies_text(r.c_angles_deg, r.gamma_angles_deg, r.intensity_cd, r.symmetry, keywords=KW, size_m=r.size_m)
    (tmp_path / "box.ies").write_bytes(ies.encode())
    c, g, cd = expand_ies(read_ies(tmp_path / "box.ies"))
    if len(c) == 1:
        cd = np.repeat(cd, len(r.c_angles_deg), axis=0)
    np.testing.assert_allclose(cd, r.intensity_cd, rtol=2e-6)
    ldt = ldt_text(r.c_angles_deg, r.gamma_angles_deg, r.intensity_cd, r.symmetry, lamp_flux_lm=800.0,
                   lorl_pct=100 * r.efficiency, dff_pct=50.0, size_m=r.size_m)
    np.testing.assert_allclose(expand_ldt(parse_ldt(ldt))[2], r.intensity_cd, rtol=1e-5)
