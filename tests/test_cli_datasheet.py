"""`python -m solver photometry ... --datasheet / --ugr / --ugr-room / --from` end to end (issue 24):
the files exist and are valid, their numbers equal the JSON's exactly, and bad input is refused.

References and tolerances:
* the numbers of a file: solves/datasheet.datasheet_from_file called here on the same file (the
  command must publish exactly those), its CSV and the LDT's direct ratios parsed back;
* a conversion: the same luminaire written as the other format must give the same table (to the
  significant digits the writers print: 7 in IES, relative 5e-7; 6 in EULUMDAT, 5e-6) and, read back, the same UGR table to
  one rounding unit (0.1); sample 3 (599 x 24 mm) moves by up to 0.3 (measured) when the
  conversion puts its luminous length along the wrong axis (docs/photometry_datasheet.md section
  2), so the axes are checked too;
* a computed lamp: a flat disk (r 5 cm, 1000 lm, Lambertian) has the luminance 1000 / (pi r^2) /
  pi in every direction below it (its 64-gon's area), and its table, area and UGR table agree
  with the datasheet module's own z-buffered/analytic area (solves/datasheet.mesh_luminous_area):
  both areas are exact for a flat disk, so to one rounding unit;
* a luminaire (a box lamp in a cup, the cup hiding it toward grazing angles): the command's lamp
  area I / L against mesh_luminous_area at 256 px on the table's grid: within 0.2 UGR per cell
  (pixel noise at the cut-off; measured 0.1).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from solver import mesh_from_arrays
from solver.cli import main as cli_main
from solver.formats.ies import expand_ies, read_ies
from solver.formats.ldt import expand_ldt, ldt_text, read_ldt
from solver.formats.meshio import write_obj
from solver.solves.datasheet import datasheet_from_file, datasheet_from_photometry, mesh_luminous_area
from solver.solves.photometry import compute_photometry
from references.closed_forms import disk_mesh

ROOT = Path(__file__).absolute().parent.parent
DATA = ROOT / "tests" / "data" / "eulumdat_ugr" / "input"
HAS_MPL = __import__("importlib.util").util.find_spec("matplotlib") is not None


def cli(*args):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "solver", "photometry", *map(str, args)], capture_output=True,
                          text=True, env=env, cwd=ROOT, timeout=600)


def as_json(ds) -> dict:
    return json.loads(json.dumps(ds.as_dict(), allow_nan=False))


def csv_matches(path, doc) -> None:
    lines = Path(path).read_text().splitlines()
    assert lines[0].split(",") == ["X/H", "Y/H", *doc["ugr"]["columns"]] and len(lines) == 20
    for line, room, values in zip(lines[1:], doc["ugr"]["rooms_h"], doc["ugr"]["values"]):
        f = line.split(",")
        assert [float(x) for x in f[:2]] == room
        assert [None if t == "-" else float(t) for t in f[2:]] == values


def datasheet_files_ok(pdf: Path) -> None:
    data = pdf.read_bytes()
    assert data.startswith(b"%PDF") and data.count(b"/Type /Page\n") + data.count(b"/Type /Page ") == 2
    for k in (1, 2):
        png = (pdf.parent / f"{pdf.stem}-{k}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        w, h = int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")
        assert abs(h / w - 297 / 210) < 0.01  # A4 portrait


def refused(proc, folder, before, fragment):
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stderr.startswith("error: ") and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert fragment in proc.stderr, proc.stderr
    assert sorted(os.listdir(folder)) == before, "nothing written"


# --- a file a designer has -------------------------------------------------------------------

@pytest.mark.slow
def test_from_ldt_every_output(tmp_path):
    src = DATA / "sample_03.ldt"
    out = {k: tmp_path / f"s3.{k}" for k in ("json", "csv", "ldt", "ies")}
    sheet = ["--datasheet", tmp_path / "s3.pdf"] if HAS_MPL else []
    r = cli("--from", src, "--json", out["json"], "--ugr", out["csv"], "--ldt", out["ldt"], "--ies", out["ies"],
            "--ugr-room", "4x8", *sheet)
    assert r.returncode == 0, r.stderr
    doc = json.loads(out["json"].read_text())
    ref = as_json(datasheet_from_file(src))
    assert doc["datasheet"] == ref and doc["format"] == "EULUMDAT"
    csv_matches(out["csv"], doc["datasheet"])
    if HAS_MPL:
        datasheet_files_ok(tmp_path / "s3.pdf")
    # stdout: the catalogues' reference cell and the --ugr-room row, as the JSON has them
    row = ref["ugr"]["values"][ref["ugr"]["rooms_h"].index([4.0, 8.0])]
    assert f"crosswise {row[0]:.1f}, endwise {row[5]:.1f}" in r.stdout
    assert "room 4H x 8H: " + ", ".join(f"{c} {v:.1f}" for c, v in zip(ref["ugr"]["columns"], row)) in r.stdout
    # the LDT: the source's bytes but its ten direct ratios (0 there), now the JSON's
    sep = b"\r\n" if b"\r\n" in src.read_bytes() else b"\n"  # the samples have LF line ends
    before, after = src.read_bytes().split(sep), out["ldt"].read_bytes().split(sep)
    ldt = read_ldt(out["ldt"])
    at = 26 + 6 * len(ldt.lamp_sets)
    assert [float(x) for x in before[at:at + 10]] == [0.0] * 10
    assert before[:at] == after[:at] and before[at + 10:] == after[at + 10:]
    assert ldt.direct_ratios == ref["direct_ratios"]["values"] == doc["direct_ratios"]
    # the IES: the same table, and the same UGR table read back (the luminous length along C90)
    c0, g0, cd0 = expand_ldt(read_ldt(src))
    c1, g1, cd1 = expand_ies(read_ies(out["ies"]))
    np.testing.assert_allclose(c1, c0)
    np.testing.assert_allclose(g1, g0)
    np.testing.assert_allclose(cd1, cd0, rtol=5e-7, atol=1e-9 * cd0.max())
    back = as_json(datasheet_from_file(out["ies"]))
    diff = np.array([[np.nan if a is None else a - b for a, b in zip(ra, rb)]
                     for ra, rb in zip(back["ugr"]["values"], ref["ugr"]["values"])])
    assert np.nanmax(np.abs(diff)) <= 0.1 + 1e-9, np.nanmax(np.abs(diff))
    assert back["luminance"]["cd_m2"] == ref["luminance"]["cd_m2"]


def test_from_ies_to_ldt(tmp_path):
    src = DATA / "sample_06.ldt"  # an up and down light, a 630 x 400 mm opening with luminous sides
    assert cli("--from", src, "--ies", tmp_path / "s6.ies").returncode == 0
    r = cli("--from", tmp_path / "s6.ies", "--ldt", tmp_path / "s6.ldt", "--json", tmp_path / "s6.json")
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "s6.json").read_text())
    ldt = read_ldt(tmp_path / "s6.ldt")
    assert ldt.direct_ratios == doc["datasheet"]["direct_ratios"]["values"] and min(ldt.direct_ratios) > 0
    assert ldt.isym == read_ldt(src).isym and ldt.dimensions_mm[3:5] == read_ldt(src).dimensions_mm[3:5]
    c0, g0, cd0 = expand_ldt(read_ldt(src))
    np.testing.assert_allclose(expand_ldt(ldt)[2], cd0, rtol=6e-6, atol=1e-9 * cd0.max())  # 7, then 6 digits
    assert as_json(datasheet_from_file(tmp_path / "s6.ldt"))["ugr"] == as_json(datasheet_from_file(src))["ugr"]


def test_an_uneven_ies_is_resampled_for_the_ldt(tmp_path):
    """An IES downlight on 0 ... 90 with a finer step near the nadir: written to EULUMDAT on an even
    0 ... 180 grid (the finest step fitting, 2.5 degrees), linear between the file's angles, 0
    beyond 90; said in the JSON's decisions."""
    g = np.array([0, 2.5, 5, 7.5, 10, 15, 20, 30, 40, 50, 60, 70, 80, 90], float)
    cd = 1000 * np.cos(np.radians(g)) ** 3
    text = ("IES:LM-63-2019\r\n[TEST] t\r\n[TESTLAB] t\r\n[ISSUEDATE] d\r\n[MANUFAC] m\r\nTILT=NONE\r\n"
            f"1 2000 1 {len(g)} 1 1 2 0.2 0.2 0\r\n1 1 30\r\n" + " ".join(f"{x:g}" for x in g) + "\r\n0\r\n"
            + " ".join(f"{x:.6g}" for x in cd) + "\r\n")
    (tmp_path / "down.ies").write_text(text, newline="")
    r = cli("--from", tmp_path / "down.ies", "--ldt", tmp_path / "down.ldt", "--json", tmp_path / "down.json")
    assert r.returncode == 0, r.stderr
    ldt = read_ldt(tmp_path / "down.ldt")
    c, gl, table = expand_ldt(ldt)
    np.testing.assert_allclose(gl, np.arange(0, 180.1, 2.5))
    # the source prints 6 significant digits here, the EULUMDAT file 6: relative 5e-6 each
    np.testing.assert_allclose(table[0], np.interp(gl, g, cd, right=0.0), rtol=1e-5, atol=1e-6)
    assert "resampled" in json.loads((tmp_path / "down.json").read_text())["decisions"]


# --- a computed table ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def disk(tmp_path_factory):
    d = tmp_path_factory.mktemp("disk")
    write_obj(d / "disk.obj", mesh_from_arrays(*disk_mesh((0, 0, 0), (0, 0, -1), 0.05, 64), name="disk")[0],
              decimals=17)
    return d


@pytest.mark.slow
def test_computed_lamp_datasheet(disk, tmp_path):
    sheet = ["--datasheet", tmp_path / "disk.pdf"] if HAS_MPL else []
    r = cli("--emitter", disk / "disk.obj", "--flux-lm", 1000, "--c-step", 15, "--gamma-step", 5, "--no-distance",
            "--json", tmp_path / "d.json", "--ldt", tmp_path / "d.ldt", "--ugr", tmp_path / "d.csv",
            "--ugr-room", "2x2", *sheet)
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "d.json").read_text())
    ds = doc["datasheet"]
    csv_matches(tmp_path / "d.csv", ds)
    assert read_ldt(tmp_path / "d.ldt").direct_ratios == ds["direct_ratios"]["values"]
    if HAS_MPL:
        datasheet_files_ok(tmp_path / "disk.pdf")
    # the luminance of a Lambertian disk: M / pi everywhere below (the 64-gon's area)
    poly = disk_mesh((0, 0, 0), (0, 0, -1), 0.05, 64)[0][1:]
    area = 0.5 * abs(np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1]))
    assert np.array(ds["luminance"]["cd_m2"]) == pytest.approx(round(1000 / area / np.pi), abs=0)
    assert ds["lor"] == 1.0 and ds["dff"] == 1.0 and ds["lamp_flux_lm"] == 1000.0
    # the same table through the datasheet module's own area (analytic for a flat disk)
    from solver.formats.meshio import read_mesh
    lamp = read_mesh(disk / "disk.obj")
    result = compute_photometry(lamp, flux_lm=1000.0, c_step_deg=15, gamma_step_deg=5)
    ref = as_json(datasheet_from_photometry(result, mesh_luminous_area(lamp), name="disk"))
    diff = np.array(ds["ugr"]["values"], float) - np.array(ref["ugr"]["values"], float)
    assert np.abs(diff).max() <= 0.1 + 1e-9
    assert ds["zonal_flux"] == ref["zonal_flux"] and ds["direct_ratios"] == ref["direct_ratios"]
    row = ds["ugr"]["values"][0]
    assert "room 2H x 2H: " + ", ".join(f"{c} {v:.1f}" for c, v in zip(ds["ugr"]["columns"], row)) in r.stdout


def cup_luminaire():
    """A 4 cm box lamp 1 cm up inside a 10 cm open-bottomed square cup: the cup hides it beyond ~70
    degrees from the nadir."""
    from solver.core.lamps import box
    lamp = box((-0.02, -0.02, 0.01), (0.02, 0.02, 0.05), False, "lamp")
    cup = box((-0.05, -0.05, 0.0), (0.05, 0.05, 0.07), True, "cup")
    n = np.cross(cup.corners[:, 1] - cup.corners[:, 0], cup.corners[:, 2] - cup.corners[:, 0])
    keep = ~((n[:, 2] > 0) & (cup.corners[:, :, 2].max(1) < 1e-9))  # no bottom: open below
    return lamp, mesh_from_arrays(cup.vertices, cup.triangles[keep], name="cup")[0]


@pytest.mark.slow
def test_luminaire_area_is_the_zbuffered_area():
    from solver import api
    lamp, cup = cup_luminaire()
    run = api.photometry(emitter=lamp, flux_lm=1000.0, occluders=(cup,), c_step_deg=15.0, gamma_step_deg=5.0,
                         resolution=128, distance=False)
    mine = api.photometry_datasheet(run, emitter=lamp, name="cup")
    area = mesh_luminous_area(lamp, occluders=(cup,), resolution=256, c_step_deg=15.0, gamma_step_deg=5.0)
    ref = datasheet_from_photometry(run.result, area, name="cup")
    a = np.array([[np.nan if v is None else v for v in row] for row in mine.ugr])
    b = np.array([[np.nan if v is None else v for v in row] for row in ref.ugr])
    assert np.array_equal(np.isnan(a), np.isnan(b)) and np.nanmax(np.abs(a - b)) <= 0.2, np.nanmax(np.abs(a - b))
    assert "I / L" in mine.luminance_area


# --- refusals --------------------------------------------------------------------------------

@pytest.fixture()
def files(tmp_path):
    up = mesh_from_arrays(*disk_mesh((0, 0, 0), (0, 0, 1), 0.05, 32), name="up")[0]
    write_obj(tmp_path / "up.obj", up)
    (tmp_path / "garbage.ldt").write_text("this is not\r\na photometric file\r\n")
    c, g = np.arange(0, 360, 15.0), np.arange(0, 181, 5.0)
    table = np.where(g[None, :] < 90, 100.0 * np.cos(np.radians(g)), 0.0) * np.ones((len(c), 1))
    (tmp_path / "nolum.ldt").write_text(ldt_text(c, g, table, "quadrant", lamp_flux_lm=1000.0, lorl_pct=50.0,
                                                 dff_pct=100.0, size_m=(0.0, 0.0, 0.0)), newline="")
    return tmp_path


REFUSALS = [
    (["--from", "{d}/garbage.ldt", "--json", "{d}/o.json"], "not a number"),
    (["--from", "{d}/notes.txt", "--json", "{d}/o.json"], "must end in .ldt"),
    (["--from", "{d}/missing.ldt", "--json", "{d}/o.json"], "not found"),
    (["--from", "{d}/nolum.ldt", "--ugr", "{d}/o.csv"], "no luminous area"),
    (["--from", str(DATA / "sample_01.ldt"), "--ugr", "{d}/o.csv", "--emitter", "{d}/up.obj"], "drop --emitter"),
    (["--from", str(DATA / "sample_01.ldt"), "--ugr-room", "5x5"], "not one of the 19 CIE 190 rooms"),
    (["--from", str(DATA / "sample_01.ldt"), "--ugr", "{d}/o.csv", "--ugr-spacing", "0.3"], "1/n H"),
    (["--from", str(DATA / "sample_01.ldt"), "--datasheet", "{d}/o.png"], ".pdf"),
    (["--emitter", "{d}/up.obj", "--flux-lm", "100", "--ugr", "{d}/o.csv", "--no-distance"], "no flux below"),
    (["--emitter", "{d}/up.obj", "--flux-w", "1", "--ugr", "{d}/o.csv", "--no-distance"], "--flux-lm"),
    (["--emitter", "{d}/up.obj", "--flux-lm", "100", "--no-distance"], "nothing to write"),
]


@pytest.mark.parametrize("args, fragment", REFUSALS)
def test_refused_in_one_line_and_nothing_written(files, args, fragment):
    if ".pdf" == fragment and not HAS_MPL:
        fragment = "matplotlib"  # checked first
    before = sorted(os.listdir(files))
    refused(cli(*[a.format(d=files) for a in args], "--quiet"), files, before, fragment)


def test_an_ies_source_is_not_converted_to_ies(tmp_path):
    assert cli("--from", DATA / "sample_01.ldt", "--ies", tmp_path / "a.ies").returncode == 0
    before = sorted(os.listdir(tmp_path))
    refused(cli("--from", tmp_path / "a.ies", "--ies", tmp_path / "b.ies", "--json", tmp_path / "b.json"), tmp_path,
            before, "IES file already")


def test_an_uplight_json_says_why_it_has_no_datasheet(files):
    r = cli("--emitter", files / "up.obj", "--flux-lm", 100, "--no-distance", "--c-step", 30, "--gamma-step", 10,
            "--json", files / "up.json", "--ldt", files / "up.ldt")
    assert r.returncode == 0, r.stderr
    doc = json.loads((files / "up.json").read_text())
    assert doc["datasheet"] is None and "no flux below the horizontal" in doc["datasheet_note"]
    assert read_ldt(files / "up.ldt").direct_ratios == [0.0] * 10  # none: the ten 0 stay


def test_the_datasheet_without_matplotlib(files, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib now raises ImportError
    before = sorted(os.listdir(files))
    code = cli_main(["photometry", "--from", str(DATA / "sample_01.ldt"), "--datasheet", str(files / "o.pdf"),
                     "--json", str(files / "o.json")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: ") and len(err.strip().splitlines()) == 1
    assert "matplotlib" in err and sorted(os.listdir(files)) == before
