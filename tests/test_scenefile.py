"""The scene file reader (solver/formats/scenefile.py) and the scene validation (solver/core/scene.py):
every mistake the issue lists is refused with one clear SolverError, before any computation."""
from __future__ import annotations

import numpy as np
import pytest

from solver.core.errors import SolverError
from solver.formats.meshio import write_obj
from solver.formats.scenefile import read_scene_file
from solver.core.scene import winding_numbers

from solver.core.lamps import box


@pytest.fixture()
def files(tmp_path):
    write_obj(tmp_path / "room.obj", box((0, 0, 0), (4, 3, 2.8), True, "room"))
    write_obj(tmp_path / "lamp.obj", box((1.9, 1.4, 2.5), (2.1, 1.6, 2.6), False, "lamp"))
    write_obj(tmp_path / "table.obj", box((1.5, 1.0, 0.7), (2.5, 2.0, 0.75), False, "table"))
    (tmp_path / "grid.csv").write_text("x,y,z,nx,ny,nz\n1,1,0.85,0,0,1\n3,2,0.85,0,0,1\n")
    (tmp_path / "inside.csv").write_text("x,y,z,nx,ny,nz\n2,1.5,0.72,0,0,1\n")
    return tmp_path


BASE = '''unit = "m"
[solve]
method = "hemicube"
tolerance = 0.001
[[object]]
name = "Lamp"
mesh = "lamp.obj"
role = "emitter"
flux_lm = 1000
[[object]]
name = "Room"
mesh = "room.obj"
role = "receiver"
reflectance = 0.5
patch_size = 0.5
[[object]]
name = "Table"
mesh = "table.obj"
role = "occluder"
reflectance = 0.3
[[grid]]
name = "Work"
points = "grid.csv"
'''


def write(files, text):
    p = files / "s.toml"
    p.write_text(text)
    return p


def test_reads_a_scene(files):
    scene, settings, info = read_scene_file(write(files, BASE))
    assert [o.name for o in scene.objects] == ["Lamp", "Room", "Table"]
    assert [o.role for o in scene.objects] == ["emitter", "receiver", "occluder"]
    assert scene.objects[1].reflectance == 0.5 and scene.objects[1].patch_size_m == 0.5
    assert scene.objects[2].patch_size_m is None
    assert settings.method == "hemicube" and settings.tolerance == 0.001 and settings.indirect
    assert scene.grids[0].points.shape == (2, 3)
    assert scene.result_unit == "lux" and scene.flux_unit == "lm"
    assert info["meshes"]["Room"].endswith("room.obj")


def test_bright_gather_is_read(files):
    _, settings, _ = read_scene_file(write(files, BASE))
    assert settings.bright_gather is True
    _, settings, _ = read_scene_file(write(files, BASE.replace('[solve]', '[solve]\nbright_gather = false')))
    assert settings.bright_gather is False


def test_units_scale_meshes_and_points(files):
    write_obj(files / "lamp_mm.obj", box((1900, 1400, 2500), (2100, 1600, 2600), False, "lamp"))
    text = BASE.replace('unit = "m"', 'unit = "mm"').replace('"lamp.obj"', '"lamp_mm.obj"')
    # the other files are in metres: read them as mm too, so everything is 1000x smaller
    scene, _, _ = read_scene_file(write(files, text))
    assert scene.objects[0].mesh.vertices.max() == pytest.approx(2.6)
    assert scene.objects[1].mesh.vertices.max() == pytest.approx(0.004)
    assert scene.grids[0].points.max() == pytest.approx(0.003)


@pytest.mark.parametrize("edit, message", [
    (lambda t: t + 'colour = "red"\n', "unknown key 'colour'"),
    (lambda t: t.replace('[solve]', '[solve]\nbounces = 3'), "unknown key 'bounces'"),
    (lambda t: t.replace('reflectance = 0.5', 'reflectance = 0.5\nalbedo = 1'), "unknown key 'albedo'"),
    (lambda t: t.replace('"room.obj"', '"nope.obj"'), "not found"),
    (lambda t: t.replace('"grid.csv"', '"nope.csv"'), "not found"),
    (lambda t: t.replace('reflectance = 0.5', 'reflectance = 1.0'), "reflectance must be < 1"),
    (lambda t: t.replace('reflectance = 0.5', 'reflectance = -0.1'), "reflectance must be >= 0"),
    (lambda t: t.replace('name = "Table"', 'name = "Room"'), "two objects or grids are named 'Room'"),
    (lambda t: t.replace('name = "Work"', 'name = "room"'), "two objects or grids"),
    (lambda t: t.replace('flux_lm = 1000', 'flux_lm = 1000\nflux_w = 10'), "exactly one of"),
    (lambda t: t.replace('flux_lm = 1000', ''), "exactly one of"),
    (lambda t: t.replace('flux_lm = 1000', 'flux_lm = -5'), "must be > 0"),
    (lambda t: t.replace('role = "occluder"', 'role = "occluder"\nflux_w = 3'), "only for emitters"),
    (lambda t: t.replace('role = "occluder"', 'role = "emitter"\nflux_w = 3'), "mix lm and W"),
    (lambda t: t.replace('role = "occluder"', 'role = "mirror"'), "role 'mirror'"),
    (lambda t: t.replace('role = "emitter"', 'role = "receiver"').replace('flux_lm = 1000', ''), "no emitter"),
    (lambda t: t.replace('"grid.csv"', '"inside.csv"'), "inside the solid 'Table'"),
    (lambda t: t.replace('unit = "m"', 'unit = "in"'), "unit must be one of"),
    (lambda t: t.replace('tolerance = 0.001', 'tolerance = "small"'), "tolerance must be a number"),
    (lambda t: t.replace('patch_size = 0.5', 'patch_size = -1'), "patch_size must be >= 0"),
    (lambda t: t.replace('name = "Work"', 'name = "../x"'), "name '../x'"),
    (lambda t: t + '[[object]\n', "not valid TOML"),
    (lambda t: t.replace('[solve]', '[solve]\nbright_gather = 1'), "bright_gather must be true or false"),
])
def test_bad_files_are_refused(files, edit, message):
    with pytest.raises(SolverError, match=message.replace("(", r"\(").replace("'", "'")):
        read_scene_file(write(files, edit(BASE)))


MATERIAL = BASE.replace('reflectance = 0.3', 'reflectance = 0.3\nKEYS')


def _material_scene(files, keys):
    return read_scene_file(write(files, MATERIAL.replace("KEYS", keys)))


def test_material_keys_are_read(files):
    """The issue 21 keys reach SceneObject and its Material; a scene without them stays Lambertian."""
    scene, _, _ = read_scene_file(write(files, BASE))
    assert not scene.has_optics and all(o.is_lambertian for o in scene.objects)
    scene, _, _ = _material_scene(files, 'specular = 0.6\nspread_deg = 2.5\nback = { reflectance = 0.4 }')
    t = scene.objects[2]
    assert scene.has_optics and not t.is_lambertian
    assert (t.material.front.reflectance, t.material.front.specular, t.material.front.spread_deg) == (0.3, 0.6, 2.5)
    assert t.material.back.reflectance == 0.4 and t.material.back.specular == 0.0
    scene, _, _ = _material_scene(files, 'specular_table = [[0, 0.5], [60, 0.6], [90, 0.65]]')
    assert scene.objects[2].material.front.specular_table == ((0.0, 0.5), (60.0, 0.6), (90.0, 0.65))
    scene, _, _ = _material_scene(files, 'transmittance = 0.5')
    m = scene.objects[2].material
    assert m.back == m.front and m.front.transmittance == 0.5  # a cover acts from both sides
    scene, _, _ = read_scene_file(write(files, BASE.replace('reflectance = 0.3', 'ior = 1.5\ntransmittance_regular = 0.9')))
    assert abs(float(scene.objects[2].material.front.regular_at(1.0)) - 0.9) < 1e-12
    scene, _, _ = _material_scene(files, 'specular = 0.0')  # a zero adds nothing
    assert scene.objects[2].is_lambertian and not scene.has_optics


@pytest.mark.parametrize("keys, words", [
    ('specular = 0.8', "the parts add up to 1.1"),
    ('specular = -0.1', "specular must not be negative"),
    ('transmittance = -0.2', "transmittance must not be negative"),
    ('specular = 0.5\nspread_deg = 46', "spread_deg must lie within 0-45 degrees, got 46"),
    ('ior = 0.95', "ior must be at least 1, got 0.95"),
    ('specular_table = [[0, 0.5], [40, 0.6], [30, 0.6]]', "specular_table row 3: theta_deg must increase"),
    ('specular_table = [[0, 0.5], [95, 0.6]]', "specular_table row 2: theta_deg must lie within 0-90"),
    ('specular_table = "high"', "specular_table must be a list"),
    ('specular = "high"', "specular must be a number"),
    ('back = 0.5', "back must be a table"),
    ('back = { transmittance = 0.1 }', "back: key 'transmittance' not allowed"),
    ('transmittance = 0.4\ntransmittance_regular = 0.4', "the parts add up to 1.1"),
    ('shininess = 3', "unknown key 'shininess'"),
])
def test_bad_material_values_are_refused(files, keys, words):
    """Every bad value: one line naming the file, the object and the key (issue 21's list)."""
    with pytest.raises(SolverError) as exc:
        _material_scene(files, keys)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(str(files / "s.toml")) and words in msg, msg
    assert "object 'Table'" in msg


def test_winding_number_inside_and_outside():
    m = box((0, 0, 0), (1, 1, 1), False)
    w = winding_numbers(np.array([[0.5, 0.5, 0.5], [2, 0.5, 0.5], [0.5, 0.5, 1.0001]]), m)
    np.testing.assert_allclose(w, [1, 0, 0], atol=1e-9)
    inward = box((0, 0, 0), (1, 1, 1), True)  # a room: points inside are not inside a solid
    assert winding_numbers(np.array([[0.5, 0.5, 0.5]]), inward)[0] == pytest.approx(-1)


# ---------------------------------------------------------------------------------------------
# the one TOML reader (solver/formats/toml.py), which the scene and the sweep files share


def test_toml_reader_messages(tmp_path):
    from solver.formats.toml import read_toml
    with pytest.raises(SolverError, match=r"nope\.toml: scene file not found"):
        read_toml(tmp_path / "nope.toml", "scene file")
    (tmp_path / "bad.toml").write_text("[solve\n")
    with pytest.raises(SolverError, match=r"bad\.toml: not valid TOML \("):
        read_toml(tmp_path / "bad.toml", "scene file")
    (tmp_path / "latin1.toml").write_bytes(b'unit = "\xe9"\n')
    with pytest.raises(SolverError, match=r"latin1\.toml: cannot read \("):
        read_toml(tmp_path / "latin1.toml", "scene file")
    (tmp_path / "dir.toml").mkdir()
    with pytest.raises(SolverError, match=r"dir\.toml: cannot read \("):
        read_toml(tmp_path / "dir.toml", "sweep file")
    (tmp_path / "ok.toml").write_text('unit = "mm"\n[solve]\nindirect = false\n')
    assert read_toml(tmp_path / "ok.toml") == {"unit": "mm", "solve": {"indirect": False}}


@pytest.mark.parametrize("kind, good, bad", [
    (str, ["a", ""], [1, True, 1.5, None]),
    (bool, [True, False], [1, 0, "true"]),
    (float, [1, 1.5, -2], [True, "1", None]),
    (int, [1, -3, 0], [1.0, True, "1"]),
])
def test_toml_typed_values(kind, good, bad):
    """typed(): bools are not numbers, floats are not integers; a float kind returns a float."""
    from solver.formats.toml import typed
    for v in good:
        out = typed("f.toml", "[t]", "k", v, kind)
        assert out == v and (type(out) is float if kind is float else type(out) is type(v))
    for v in bad:
        with pytest.raises(SolverError, match=r"^f\.toml: \[t\]: k must be "):
            typed("f.toml", "[t]", "k", v, kind)


def test_toml_tables_and_numbers():
    from solver.formats.toml import number, table
    keys = {"name": str, "x": float}
    assert table("f.toml", "[t]", {"x": 2}, keys) == {"x": 2.0}
    for doc, msg in (([1], r"\[t\] must be a table"), ({"y": 1}, r"\[t\]: unknown key 'y' \(known: name, x\)"),
                     ({"x": 1}, r"\[t\]: missing key 'name'")):
        with pytest.raises(SolverError, match=msg):
            table("f.toml", "[t]", doc, keys, required=("name",))
    assert number("f.toml", "n", 3.0, integer=True) == 3 and type(number("f.toml", "n", 3.0, integer=True)) is int
    for v, kw, msg in ((float("nan"), {}, "expected a number"), (True, {}, "expected a number"),
                       (2.5, {"integer": True}, "expected an integer"), (0, {"positive": True}, "must be positive")):
        with pytest.raises(SolverError, match=msg):
            number("f.toml", "n", v, **kw)


def test_scene_and_sweep_files_refuse_alike(files):
    """Both files go through the one reader: the same words for the same mistake."""
    from solver.sweep import load_sweep
    (files / "sweep.toml").write_text('colour = 1\n[lamp]\ngenerator = "spiral_cfl"\n[measure]\nflux_lm = 9\n')
    msgs = []
    for read, path in ((read_scene_file, write(files, "colour = 1\n" + BASE)), (load_sweep, files / "sweep.toml")):
        with pytest.raises(SolverError) as exc:
            read(path)
        msgs.append(str(exc.value).split(": ", 1)[1])
    assert msgs[0].startswith("unknown key 'colour' (known: ") and msgs[1].startswith("unknown key 'colour' (known: ")
    for read, what in ((read_scene_file, "scene file"), (load_sweep, "sweep file")):
        with pytest.raises(SolverError, match=f"{what} not found"):
            read(files / "missing.toml")
