"""Cancel and errors leave the scene exactly as it was, previous results included."""
import os

import pytest

bpy = pytest.importorskip("bpy")

from addon_scenes import snapshot, square_over_desk  # noqa: E402


@pytest.fixture
def computed(extension):
    """A scene with results from a first run, then settings changed for a second one."""
    lamp, desk = square_over_desk(0.2, 0.5, desk=1.0, patch=0.3)
    assert bpy.ops.hemilux.compute() == {"FINISHED"}
    desk.hemilux.patch_size = 0.05  # 1682 patches: several solver chunks
    return lamp, desk


def _files(scene):
    out = scene.hemilux.output_folder
    return {f: os.path.getmtime(os.path.join(out, f)) for f in os.listdir(out)}


def test_cancel_leaves_the_scene_unchanged(extension, computed):
    scene = bpy.context.scene
    before, files = snapshot(), _files(scene)
    job = extension.addon.ops.Job(bpy.context)  # what the modal operator steps from its timer
    assert job.step(0.0) is False, "still running after one chunk"
    assert 0.0 <= job.progress < 1.0 and job.status
    job.cancel()
    assert snapshot() == before
    assert _files(scene) == files, "nothing written"


@pytest.mark.parametrize("case", ["no emitter", "flux unit", "resolution", "output folder", "huge patches"])
def test_errors_leave_the_scene_unchanged(extension, computed, case, tmp_path):
    lamp, desk = computed
    s = bpy.context.scene.hemilux
    message = {
        "no emitter": "no object has the role Emitter",
        "flux unit": "no fixed conversion",
        "resolution": "resolution 5 outside",
        "output folder": "cannot create the output folder",
        "huge patches": "choose a larger patch size",
    }[case]
    if case == "no emitter":
        lamp.hemilux.role = "NONE"
    elif case == "flux unit":
        lamp.hemilux.flux_unit = "LM"
    elif case == "resolution":
        s.method, s.resolution = "hemicube", 5
    elif case == "output folder":
        blocker = tmp_path / "a_file"
        blocker.write_text("not a folder")
        s.output_folder = str(blocker / "out")
    else:
        desk.hemilux.patch_size = 1e-4
    before = snapshot()
    with pytest.raises(RuntimeError, match=message):
        bpy.ops.hemilux.compute()
    assert snapshot() == before


def test_receiver_deleted_during_the_run(extension, computed):
    """The modal run lets the user edit the scene meanwhile: applying then fails cleanly."""
    lamp, desk = computed
    job = extension.addon.ops.Job(bpy.context)
    job.step(0.0)
    bpy.data.objects.remove(desk)
    before = snapshot()
    assert job.step() is True
    with pytest.raises(extension.solver.SolverError, match="deleted or renamed"):
        job.apply(bpy.context)
    assert snapshot() == before


def test_the_snapshot_sees_a_computation(extension, computed):
    """The check above is not vacuous: a run that succeeds does change the snapshot."""
    before = snapshot()
    assert bpy.ops.hemilux.compute() == {"FINISHED"}
    assert snapshot() != before
