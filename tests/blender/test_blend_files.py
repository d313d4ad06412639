"""The committed .blend files are written by Blender 4.2, so that every version the manifest
promises opens them: 4.2 cannot read a file saved by 5.0 (its new file header), 5.0 reads 4.2's.

Two checks per file: the file header read as bytes, without Blender (zstd-compressed files are
decompressed first; a 4.2 header is "BLENDER" + pointer size '-'/'_' + endianness 'v'/'V' +
"402", 12 bytes; 5.0 writes "BLENDER17-01v0500"), and opening it with the Blender of this
environment (`make test` runs this on 4.2.23 and 5.0.1). And the generator keeps working on 4.2,
and refuses other versions.
"""
import gzip
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = Path(__file__).resolve().parents[2]
FILES = sorted(ROOT.glob("blend_scenes/*.blend")) + sorted(Path(__file__).parent.glob("*.blend"))
GENERATOR = ROOT / "blend_scenes" / "make_blend_scenes.py"


def blend_header(path) -> bytes:
    with open(path, "rb") as f:
        head = f.read(4)
    if head == b"\x28\xb5\x2f\xfd":  # zstd (Blender 3.0+ compression)
        import zstandard  # a dependency of the bpy wheel

        with open(path, "rb") as f, zstandard.ZstdDecompressor().stream_reader(f) as z:
            return z.read(17)
    if head[:2] == b"\x1f\x8b":
        with gzip.open(path, "rb") as z:
            return z.read(17)
    with open(path, "rb") as f:
        return f.read(17)


def test_there_are_files():
    assert {p.name for p in FILES} >= {"spiral_desk.blend", "stick_room.blend", "materials_4_2.blend"}


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_saved_by_4_2(path):
    head = blend_header(path)
    m = re.match(rb"BLENDER[-_][vV](\d{3})", head)
    assert m, f"{path.name}: not a 4.x file header: {head!r}"
    assert m.group(1) == b"402", f"{path.name} was saved by Blender {m.group(1).decode()}: regenerate it with 4.2"


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_opens(extension, path):
    assert bpy.ops.wm.open_mainfile(filepath=str(path)) == {"FINISHED"}
    assert tuple(bpy.data.version[:2]) == (4, 2)
    assert len(bpy.data.objects) + len(bpy.data.materials) > 0


def test_the_generator(tmp_path):
    """make_blend_scenes.py on 4.2 writes the same files (their objects and roles, read back);
    on any other version it refuses (exit 2) and writes nothing."""
    env = {k: v for k, v in os.environ.items() if k != "BLENDER_USER_RESOURCES"}
    proc = subprocess.run([sys.executable, str(GENERATOR), "--out-dir", str(tmp_path)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=600)
    if tuple(bpy.app.version[:2]) != (4, 2):
        assert proc.returncode == 2 and "error: bpy" in proc.stderr, proc.stdout + proc.stderr
        assert list(tmp_path.iterdir()) == []
        return
    assert proc.returncode == 0, proc.stdout + proc.stderr
    written = sorted(p.name for p in tmp_path.iterdir())
    assert written == sorted(p.name for p in FILES)
    for committed in FILES:
        fresh = tmp_path / committed.name
        assert re.match(rb"BLENDER[-_][vV]402", blend_header(fresh))
        assert _contents(fresh) == _contents(committed), committed.name


def _contents(path):
    bpy.ops.wm.open_mainfile(filepath=str(path))
    obs = {ob.name: (ob.type, tuple(round(x, 6) for x in ob.location), ob.hemilux.role,
                     len(ob.data.vertices) if ob.type == "MESH" else None)
           for ob in bpy.data.objects}
    return obs, sorted(m.name for m in bpy.data.materials)


@pytest.mark.parametrize("name", ["luminaire", "office", "downlight", "covered_lamp"])
def test_scene_blend_equals_its_scene_file(extension, name):
    """luminaire.blend and office.blend hold their scene files' objects: what the add-on hands
    the solver (ops.gather -> ops.solver_scene) against solver.read_scene_file of the .toml.
    Tolerances: Blender stores vertices, fluxes, patch sizes and colours as float32 (relative
    6e-8; coordinates of a few metres: atol 1e-6 m)."""
    solver, ops = extension.solver, extension.addon.ops
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "blend_scenes" / f"{name}.blend"))
    assert bpy.context.scene.hemilux.interreflections
    mine, _ = ops.solver_scene(ops.gather(bpy.context))
    ref, _, _ = solver.read_scene_file(ROOT / "blend_scenes" / name / f"{name}.toml")
    by_name = {o.name: o for o in mine.objects}
    assert sorted(by_name) == sorted(o.name for o in ref.objects)
    for o in ref.objects:
        m = by_name[o.name]
        assert (m.role, m.flux_kind) == (o.role, o.flux_kind), o.name
        if o.flux_lm is not None:
            assert m.flux_lm == pytest.approx(o.flux_lm, rel=1e-6)
        assert m.reflectance == pytest.approx(o.reflectance, abs=1e-6), o.name
        assert (m.patch_size_m or 0.0) == pytest.approx(o.patch_size_m or 0.0, rel=1e-6), o.name
        # the optics keys through the Principled mapping (float32 sockets: the fractions 1e-6,
        # the spread through Roughness^2 and atan: 1e-4 degrees)
        assert set(m.optics_keys) == set(o.optics_keys), o.name
        for k, v in o.optics_keys.items():
            assert m.optics_keys[k] == pytest.approx(v, abs=1e-4 if k == "spread_deg" else 1e-6), (o.name, k)
        assert len(m.mesh.triangles) == len(o.mesh.triangles), o.name
        np.testing.assert_allclose(np.sort(m.mesh.corners.reshape(-1, 9), 0),
                                   np.sort(o.mesh.corners.reshape(-1, 9), 0), atol=1e-6)
    assert [g.name for g in mine.grids] == [g.name for g in ref.grids]
    for g, h in zip(mine.grids, ref.grids):
        np.testing.assert_allclose(g.points, h.points, atol=1e-6)
        np.testing.assert_allclose(g.normals, h.normals, atol=1e-12)
