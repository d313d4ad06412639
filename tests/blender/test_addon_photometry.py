"""Export Photometry (issue 10 item 6): the files equal the `python -m solver photometry`
command's for the same meshes, and the panel's figures equal the command's JSON.

The operator calls the solver's API on the meshes in memory and writes only the files asked for
(IES, LDT, JSON; the PNG needs matplotlib); the reference is the command run on OBJ files this test
writes from the same evaluated meshes with 17 decimals, which round-trip float64 exactly. Equality
is exact for the IES and LDT text (the same code on the same input; ISSUEDATE is the day, the same
in both runs unless the test straddles midnight) once the command's source names ("Lamp.obj") are
read as the operator's ("Lamp"), and for every JSON value except `seconds` and the inputs (file
names there, object names here); the panel's FloatProperty values are float32 (rel 1e-6). The
datasheet (issue 24): its files and numbers, and what the panel says where matplotlib is missing.
"""
import json
import subprocess
import sys
from importlib import import_module
from pathlib import Path

import pytest

bpy = pytest.importorskip("bpy")

from test_addon_scene import luminaire  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def test_export_photometry_equals_the_command(extension, tmp_path):
    lamp, desk, box = luminaire()
    s = bpy.context.scene.hemilux
    s.photometry_c_step, s.photometry_gamma_step, s.photometry_resolution = 30.0, 10.0, 32
    bpy.context.view_layer.objects.active = lamp
    assert bpy.ops.hemilux.export_photometry() == {"FINISHED"}
    out = Path(s.output_folder)
    assert not list(out.glob("*.obj"))  # no temporary files: the meshes stay in memory

    ref = tmp_path / "ref"
    ref.mkdir()
    write_obj = import_module(extension.__name__ + ".solver.formats.meshio").write_obj
    depsgraph = bpy.context.evaluated_depsgraph_get()
    for ob in (lamp, box):
        write_obj(ref / f"{ob.name}.obj", extension.addon.scene_io.solid(
            ob, depsgraph, extension.addon.scene_io.metres_per_unit(bpy.context.scene), []), decimals=17)
    cmd = [sys.executable, "-m", "solver", "photometry", "--emitter", str(ref / "Lamp.obj"),
           "--flux-w", repr(lamp.hemilux.flux), "--occluder", str(ref / "Reflector.obj"),
           "--c-step", "30", "--gamma-step", "10", "--resolution", "32", "--no-distance", "--quiet", "--ies", str(ref / "Lamp.ies"),
           "--ldt", str(ref / "Lamp.ldt"), "--json", str(ref / "Lamp.json")]
    run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    for name in ("Lamp.ies", "Lamp.ldt"):
        mine, theirs = (out / name).read_bytes(), (ref / name).read_bytes()
        assert mine == theirs.replace(b".obj", b""), name
    mine, theirs = (json.loads((d / "Lamp.json").read_text()) for d in (out, ref))
    for doc in (mine, theirs):
        for key in ("seconds", "table_seconds", "inputs"):  # timings; file names / object names
            doc.pop(key, None)
    assert mine == theirs

    p = s.photometry
    assert p.valid and p.emitter == "Lamp" and p.intensity_unit == "W/sr"
    assert p.efficiency == pytest.approx(theirs["efficiency"], rel=1e-6)
    assert p.max_intensity == pytest.approx(theirs["max_intensity_cd"], rel=1e-6)
    assert p.beam_angle == pytest.approx(theirs["beam_angle_deg"], rel=1e-6)
    assert 0.0 < p.efficiency < 1.0  # the reflector sends part of the light back to the lamp
    from test_addon_register import draw_all
    labels = [t for kind, t in draw_all(extension) if kind == "label"]
    assert f"Efficiency: {p.efficiency:.1%}" in labels
    assert any(t.startswith("Maximum intensity: ") and t.endswith(" W/sr") for t in labels)
    assert f"Beam angle: {p.beam_angle:.1f}\u00b0" in labels


def lm_luminaire(s):
    """The luminaire of test_addon_scene with its lamp in lumens (a datasheet is in cd), coarse steps."""
    lamp, desk, box = luminaire()
    lamp.hemilux.flux, lamp.hemilux.flux_unit = 1000.0, "LM"
    s.photometry_c_step, s.photometry_gamma_step, s.photometry_resolution = 30.0, 10.0, 32
    bpy.context.view_layer.objects.active = lamp
    return lamp


def labels(extension):
    from test_addon_register import draw_all
    return [t for kind, t in draw_all(extension) if kind == "label"]


def test_export_with_datasheet(extension, monkeypatch):
    """Where matplotlib can be imported (the 5.0 test environment has it): the datasheet's PDF and
    pages, the UGR CSV, and the JSON holding the same numbers as the CSV and the LDT. Where it
    cannot (4.2's, Blender itself): the panel says how to get it and the operator refuses with one
    message, writing nothing."""
    s = bpy.context.scene.hemilux
    lm_luminaire(s)
    out = Path(s.output_folder)
    if not extension.addon.ops.datasheet_available():
        assert "Datasheet (PDF): needs matplotlib" in labels(extension)
        with pytest.raises(RuntimeError, match="matplotlib"):
            bpy.ops.hemilux.export_photometry(datasheet=True)
        assert not out.exists() or not list(out.iterdir())
        return
    assert "Datasheet (PDF): needs matplotlib" not in labels(extension)
    assert bpy.ops.hemilux.export_photometry(datasheet=True) == {"FINISHED"}
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["Lamp.ies", "Lamp.ldt", "Lamp.json", "Lamp.png", "Lamp_ugr.csv", "Lamp_datasheet.pdf",
                            "Lamp_datasheet-1.png", "Lamp_datasheet-2.png"])
    pdf = (out / "Lamp_datasheet.pdf").read_bytes()
    assert pdf.startswith(b"%PDF") and pdf.count(b"/Type /Page\n") + pdf.count(b"/Type /Page ") == 2
    doc = json.loads((out / "Lamp.json").read_text())["datasheet"]
    rows = [line.split(",") for line in (out / "Lamp_ugr.csv").read_text().splitlines()]
    assert rows[0] == ["X/H", "Y/H", *doc["ugr"]["columns"]] and len(rows) == 20
    for row, room, values in zip(rows[1:], doc["ugr"]["rooms_h"], doc["ugr"]["values"]):
        assert [float(x) for x in row[:2]] == room
        assert [None if t == "-" else float(t) for t in row[2:]] == values
    ldt = import_module(extension.__name__ + ".solver.formats.ldt").read_ldt(out / "Lamp.ldt")
    assert ldt.direct_ratios == doc["direct_ratios"]["values"] and 0 < min(ldt.direct_ratios)
    p = s.photometry
    row = doc["ugr"]["values"][doc["ugr"]["rooms_h"].index([4.0, 8.0])]
    assert (p.ugr_crosswise, p.ugr_endwise) == pytest.approx((row[0], row[5]), abs=1e-5)
    assert f"UGR 4H x 8H, 70/50/20: {row[0]:.1f} crosswise, {row[5]:.1f} endwise" in labels(extension)


def test_without_matplotlib_the_panel_says_how_and_the_rest_is_written(extension, monkeypatch):
    """Blender's own Python has no matplotlib (simulated here where it has): the panel's how-to,
    the datasheet refused with a message (never a traceback), nothing written; the plain export
    still writes the UGR table and the JSON with the datasheet's numbers."""
    monkeypatch.setattr(extension.addon.ops, "_MATPLOTLIB", [False])
    s = bpy.context.scene.hemilux
    lm_luminaire(s)
    out = Path(s.output_folder)
    assert "Datasheet (PDF): needs matplotlib" in labels(extension)
    with pytest.raises(RuntimeError, match="matplotlib, which Blender does not bundle"):
        bpy.ops.hemilux.export_photometry(datasheet=True)
    assert not out.exists() or not list(out.iterdir())
    assert bpy.ops.hemilux.export_photometry() == {"FINISHED"}
    assert sorted(p.name for p in out.iterdir()) == ["Lamp.ies", "Lamp.json", "Lamp.ldt", "Lamp_ugr.csv"]
    doc = json.loads((out / "Lamp.json").read_text())
    assert doc["datasheet"]["ugr"]["values"] and doc["datasheet"]["lamp_flux_lm"] == 1000.0


def test_an_uplight_has_no_datasheet_but_its_files(extension, monkeypatch):
    """No downward flux: no UGR table (a warning), the IES, LDT (its ten direct ratios 0) and JSON
    (datasheet null, and why) still written; asked for, the datasheet is refused."""
    monkeypatch.setattr(extension.addon.ops, "_MATPLOTLIB", [False])
    s = bpy.context.scene.hemilux
    lamp = lm_luminaire(s)
    bpy.data.objects["Reflector"].hemilux.role = "NONE"
    lamp.rotation_euler = (0.0, 0.0, 0.0)  # the one-sided square now faces up
    out = Path(s.output_folder)
    assert bpy.ops.hemilux.export_photometry() == {"FINISHED"}
    assert sorted(p.name for p in out.iterdir()) == ["Lamp.ies", "Lamp.json", "Lamp.ldt"]
    doc = json.loads((out / "Lamp.json").read_text())
    assert doc["datasheet"] is None and "no flux below the horizontal" in doc["datasheet_note"]
    ldt = import_module(extension.__name__ + ".solver.formats.ldt").read_ldt(out / "Lamp.ldt")
    assert ldt.direct_ratios == [0.0] * 10
    assert s.photometry.ugr_crosswise == -1.0
