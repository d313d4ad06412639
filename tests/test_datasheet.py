"""The datasheet (solves/datasheet.py, report/): its printed numbers against the JSON's, exactly;
the catalogue CSV; the files; the same luminaire read from IES and EULUMDAT; a datasheet from a
hemilux mesh (luminance against I / A_p by hand); bad input.

Exact means exact: every number printed on the pages (the matplotlib table cells, read back from
the figures) and every CSV field, parsed, equals the value in the JSON (as_dict through json) with
==, and its text is the one formatting of report/tables.py.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from solver import SolverError, mesh_from_arrays
from solver.api import write_files as write_outputs
from solver.formats.ies import ies_text
from solver.formats.ldt import ldt_text
from solver.solves.datasheet import datasheet_from_file, datasheet_from_photometry, mesh_luminous_area
from solver.solves.photometry import compute_photometry
from references.closed_forms import disk_mesh

DATA = Path(__file__).parent / "data" / "eulumdat_ugr" / "input"
C = np.arange(0, 360, 15.0)
G = np.arange(0, 181, 5.0)


def as_json(ds) -> dict:
    return json.loads(json.dumps(ds.as_dict(), allow_nan=False))


@pytest.fixture(scope="module")
def sheet():
    return datasheet_from_file(DATA / "sample_06.ldt")  # up and down light, luminous sides


def _cells(fig_list, gid):
    pytest.importorskip("matplotlib")
    from matplotlib.table import Table
    tables = [t for f in fig_list for t in f.findobj(Table) if t.get_gid() == gid]
    assert len(tables) == 1, gid
    cells = tables[0].get_celld()
    rows = 1 + max(r for r, _ in cells)
    cols = 1 + max(c for _, c in cells)
    return [[cells[r, c].get_text().get_text() for c in range(cols)] for r in range(rows)]


def _same(text: str, value) -> None:
    number = text.split(" ")[0]
    assert float(number) == value, (text, value)


def test_printed_numbers_are_the_json(sheet):
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt
    from solver.report.datasheet import pages
    doc = as_json(sheet)
    figs = pages(sheet)
    try:
        summary = _cells(figs, "summary")[1:]
        for (label, text), key in zip(summary, ("lamp_flux_lm", "luminaire_flux_lm", "efficiency", "lor", "dlor",
                                                "ulor", "dff", "max_intensity_cd_klm")):
            _same(text, doc[key])
        for gid, key in (("zones", "zonal_flux"), ("cumulative", "cumulative_flux")):
            rows = _cells(figs, gid)[1:]
            assert len(rows) == len(doc[key])
            for row, z in zip(rows, doc[key]):
                assert row[0] == f"{z['from_deg']:g}-{z['to_deg']:g}"
                for text, k in zip(row[1:], ("lm", "pct_lamp", "pct_luminaire")):
                    _same(text, z[k])
        lum = _cells(figs, "luminance")[1:]
        assert len(lum) == 9
        for j, row in enumerate(lum):
            _same(row[0], doc["luminance"]["gammas_deg"][j])
            for p, text in enumerate(row[1:]):
                _same(text, doc["luminance"]["cd_m2"][p][j])
        dr = _cells(figs, "direct_ratios")[1:]
        assert [float(k) for k, _ in dr] == doc["direct_ratios"]["room_indices"]
        assert [float(v) for _, v in dr] == doc["direct_ratios"]["values"]
        ugr = _cells(figs, "ugr")
        assert len(ugr) == 20 and len(ugr[0]) == 12
        for row, room, values in zip(ugr[1:], doc["ugr"]["rooms_h"], doc["ugr"]["values"]):
            assert [float(x) for x in row[:2]] == room
            assert [None if t == "-" else float(t) for t in row[2:]] == values
    finally:
        for f in figs:
            plt.close(f)


def test_csv_is_the_json(sheet):
    from solver.report.tables import ugr_csv_text
    doc = as_json(sheet)
    lines = ugr_csv_text(sheet).splitlines()
    assert lines[0].split(",") == ["X/H", "Y/H"] + doc["ugr"]["columns"]
    assert doc["ugr"]["columns"][0] == "crosswise 70/50/20" and doc["ugr"]["columns"][9] == "endwise 30/30/20"
    assert len(lines) == 20
    for line, room, values in zip(lines[1:], doc["ugr"]["rooms_h"], doc["ugr"]["values"]):
        f = line.split(",")
        assert len(f) == 12 and [float(x) for x in f[:2]] == room
        assert [None if t == "-" else float(t) for t in f[2:]] == values
    assert doc["ugr"]["rooms_h"][0] == [2.0, 2.0] and doc["ugr"]["rooms_h"][-1] == [12.0, 8.0]


@pytest.mark.slow
def test_files_are_written(sheet, tmp_path):
    pytest.importorskip("matplotlib")
    from solver.report.datasheet import datasheet_writers
    files = datasheet_writers(sheet, tmp_path / "out" / "sheet.pdf")
    write_outputs(files)
    pdf = (tmp_path / "out" / "sheet.pdf").read_bytes()
    assert pdf.startswith(b"%PDF") and pdf.count(b"/Type /Page\n") + pdf.count(b"/Type /Page ") == 2
    for k in (1, 2):
        assert (tmp_path / "out" / f"sheet-{k}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(SolverError, match=r"\.pdf"):
        datasheet_writers(sheet, tmp_path / "sheet.png")


def test_without_matplotlib(sheet, monkeypatch, tmp_path):
    from solver.report import datasheet as report
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib now raises ImportError
    with pytest.raises(SolverError) as err:
        report.datasheet_writers(sheet, tmp_path / "sheet.pdf")
    assert "matplotlib" in str(err.value) and "\n" not in str(err.value)
    assert not list(tmp_path.iterdir())


def quadrant_table():
    cc, gg = np.meshgrid(np.radians(C), np.radians(G), indexing="ij")
    i = 900 * np.cos(gg) * (1 + 0.3 * np.cos(2 * cc) * np.sin(gg))
    return np.where(gg <= np.pi / 2 + 1e-12, i, 40 * np.sin(gg))


def test_same_luminaire_from_ies_and_ldt(tmp_path):
    """One table written by hemilux's IES and LDT writers (flat 0.5 x 0.2 m opening, so the two
    formats' length axes do not matter): the same numbers, to the rounding of the LDT's 6 digits."""
    i, lamp = quadrant_table(), 4000.0
    (tmp_path / "a.ies").write_text(ies_text(C, G, i, "quadrant", keywords={
        "TEST": "t", "TESTLAB": "t", "ISSUEDATE": "2026-12-22", "MANUFAC": "t"}, size_m=(0.5, 0.2, 0.0),
        lumens_per_lamp=lamp), newline="")
    (tmp_path / "a.ldt").write_text(ldt_text(C, G, i, "quadrant", lamp_flux_lm=lamp, lorl_pct=80.0,
                                             dff_pct=90.0, size_m=(0.5, 0.2, 0.0)), newline="")
    a, b = as_json(datasheet_from_file(tmp_path / "a.ies")), as_json(datasheet_from_file(tmp_path / "a.ldt"))
    for key in ("lamp_flux_lm", "luminaire_flux_lm", "lor", "dff"):
        assert a[key] == pytest.approx(b[key], abs=1e-4), key
    np.testing.assert_allclose(a["luminance"]["cd_m2"], b["luminance"]["cd_m2"], atol=1.0)
    np.testing.assert_allclose(a["direct_ratios"]["values"], b["direct_ratios"]["values"], atol=1e-3)
    np.testing.assert_allclose(a["ugr"]["values"], b["ugr"]["values"], atol=0.1 + 1e-9)
    assert "absolute" not in a["decisions"]["lamp_flux"]


def test_hemilux_disk_datasheet():
    """A Lambertian disk lamp (r 0.05 m, 1000 lm, facing down): L = M / pi = 1000 / (pi r^2) / pi
    toward every direction below; the table is analytic and the area analytic, so to 1e-9."""
    lamp = mesh_from_arrays(*disk_mesh((0, 0, 0), (0, 0, -1), 0.05, 64), name="disk")[0]
    result = compute_photometry(lamp, flux_lm=1000.0)
    ds = datasheet_from_photometry(result, mesh_luminous_area(lamp), name="disk")
    np.testing.assert_allclose(ds.luminance_cd_m2, round(1000.0 / (np.pi * 0.05 ** 2) / np.pi), atol=0)
    assert ds.efficiency == 1.0 and ds.dff == 1.0 and ds.lor == 1.0
    assert all(v is not None for row in ds.ugr for v in row)
    assert "analytic" in ds.luminance_area


def test_zbuffered_area_through_a_hole():
    """The same disk behind an opaque plate 1 mm below with a 64-gon hole of radius 0.02 m: from
    below the eye sees the hole's area x cos(gamma) of the disk (the hole, shifted by 1 mm tan(gamma)
    <= 11.4 mm, stays inside the disk). z-buffered at 256 px across 0.1 m (0.4 mm pixels, the hole
    51 px in radius): measured 0.62 % at worst on the 24 x 19 grid; bound 1 %. (A coarse grid of views
    here: 456 views of this plate take 2 minutes on a shared machine.)"""
    lamp = mesh_from_arrays(*disk_mesh((0, 0, 0), (0, 0, -1), 0.05, 64), name="disk")[0]
    n, rho, outer = 64, 0.02, 0.07  # the plate covers the disk seen from any gamma <= 85
    ang = 2 * np.pi * np.arange(n) / n
    ring = np.concatenate([np.stack([rho * np.cos(ang), rho * np.sin(ang), np.full(n, -0.001)], 1),
                           np.stack([outer * np.cos(ang), outer * np.sin(ang), np.full(n, -0.001)], 1)])
    j = np.arange(n)
    tri = np.concatenate([np.stack([j, (j + 1) % n, n + j], 1),
                          np.stack([(j + 1) % n, n + (j + 1) % n, n + j], 1)])
    plate = mesh_from_arrays(ring, tri, name="plate")[0]
    area = mesh_luminous_area(lamp, occluders=(plate,), resolution=256, c_step_deg=90.0, gamma_step_deg=15.0)
    hole = 0.5 * n * rho ** 2 * np.sin(2 * np.pi / n)
    gg = area.gamma_deg[area.gamma_deg <= 85]
    expect = hole * np.cos(np.radians(gg))[None, :]
    np.testing.assert_allclose(area.area_m2[:, :len(gg)], np.broadcast_to(expect, (len(area.c_deg), len(gg))),
                               rtol=0.01)
    assert "z-buffered at 256 px" in area.how


def test_luminous_mask():
    v1, t1 = disk_mesh((0, 0, 0), (0, 0, -1), 0.05, 32)
    v2, t2 = disk_mesh((0.2, 0, 0), (0, 0, -1), 0.05, 32)
    both = mesh_from_arrays(np.vstack([v1, v2]), np.vstack([t1, t2 + len(v1)]), name="two")[0]
    area = mesh_luminous_area(both, luminous=np.arange(len(both.triangles)) < 32)
    single = mesh_luminous_area(mesh_from_arrays(v1, t1, name="one")[0])
    np.testing.assert_allclose(area.area_m2, single.area_m2, rtol=1e-12)


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text, newline="")
    return p


@pytest.mark.parametrize("case, match", [
    ("garbage.ldt", "not a number"), ("notes.txt", "must end in .ldt"), ("point.ies", "point"),
    ("up.ldt", "no flux below the horizontal"), ("nolum.ldt", "no luminous area"),
    ("missing.ldt", "file not found")])
def test_bad_files(tmp_path, case, match):
    up = np.where(G[None, :] > 90, 50.0, 0.0) * np.ones((len(C), 1))
    texts = {
        "garbage.ldt": "this is not\r\na photometric file\r\n",
        "notes.txt": "x",
        "point.ies": ies_text(C, G, quadrant_table(), "quadrant", keywords={
            "TEST": "t", "TESTLAB": "t", "ISSUEDATE": "d", "MANUFAC": "t"}, size_m=(0.0, 0.0, 0.0)),
        "up.ldt": ldt_text(C, G, up, "quadrant", lamp_flux_lm=1000.0, lorl_pct=50.0, dff_pct=0.0,
                           size_m=(0.3, 0.3, 0.0)),
        "nolum.ldt": ldt_text(C, G, quadrant_table(), "quadrant", lamp_flux_lm=1000.0, lorl_pct=50.0,
                              dff_pct=100.0, size_m=(0.0, 0.0, 0.0)),
    }
    path = tmp_path / case if case not in texts else _write(tmp_path, case, texts[case])
    with pytest.raises(SolverError, match=match) as err:
        datasheet_from_file(path)
    assert "\n" not in str(err.value)


def test_ldt_direct_ratios_for_the_writer():
    from solver.solves.datasheet import ldt_direct_ratios, table_of
    lamp = mesh_from_arrays(*disk_mesh((0, 0, 0), (0, 0, -1), 0.05, 64), name="disk")[0]
    result = compute_photometry(lamp, flux_lm=1000.0)
    ds = datasheet_from_photometry(result, mesh_luminous_area(lamp))
    assert ldt_direct_ratios(table_of(result)) == ds.direct_ratios
    up = compute_photometry(mesh_from_arrays(*disk_mesh((0, 0, 0), (0, 0, 1), 0.05, 64))[0], flux_lm=1000.0)
    assert ldt_direct_ratios(table_of(up)) is None
    with pytest.raises(SolverError, match="in cd"):
        table_of(compute_photometry(lamp, flux_w=10.0))


def test_importing_the_datasheet_does_not_import_matplotlib():
    import subprocess
    code = ("import sys, solver.solves.datasheet, solver.solves.glare, solver.report.datasheet, "
            "solver.report.tables\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib'))")
    r = subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).parent.parent, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
