"""The interactive path: the compute operator's modal() stepping a Job from timer events.

Background mode has no event loop, so modal() is called here directly with stand-in events, on a
stand-in for the operator instance; it is the same function the panel's button runs."""
import types

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon_scenes import attribute, snapshot, square_over_desk  # noqa: E402


class Operator:
    """Stands in for the running HEMILUX_OT_compute instance (operators cannot be made directly)."""

    def __init__(self, cls, job):
        self.reports, self._job, self._timer = [], job, None
        for name in ("modal", "_finish", "_report_done", "cancel"):
            setattr(self, name, types.MethodType(getattr(cls, name), self))

    def report(self, kind, message):
        self.reports.append((set(kind).pop(), message))


def event(kind):
    return types.SimpleNamespace(type=kind, value="PRESS")


@pytest.fixture
def started(extension, monkeypatch):
    """A scene with earlier results and a new run started as invoke() starts it; one solver
    chunk per timer tick."""
    lamp, desk = square_over_desk(0.2, 0.5, desk=1.0, patch=0.3)
    bpy.ops.hemilux.compute()
    desk.hemilux.patch_size = 0.05  # 1682 patches, several chunks
    ops = extension.addon.ops
    monkeypatch.setattr(ops, "TICK_S", 0.0)
    rt = bpy.context.window_manager.hemilux
    before = snapshot()
    op = Operator(ops.HEMILUX_OT_compute, ops.Job(bpy.context))
    rt.running = True
    return op, rt, before


def test_modal_runs_to_the_end(started):
    op, rt, _ = started
    progress, ret = [], {"RUNNING_MODAL"}
    assert op.modal(bpy.context, event("MOUSEMOVE")) == {"PASS_THROUGH"}
    for _ in range(10000):
        ret = op.modal(bpy.context, event("TIMER"))
        if ret != {"RUNNING_MODAL"}:
            break
        progress.append(rt.progress)
        assert rt.running and rt.status
    assert ret == {"FINISHED"} and not rt.running and rt.progress == 0.0
    assert len(progress) >= 2 and progress == sorted(progress)
    modal_values = attribute(bpy.data.objects["Desk_hemilux"].data, "irradiance_w_m2_face")
    assert len(modal_values) == 1682
    assert bpy.ops.hemilux.compute() == {"FINISHED"}  # execute() gives the same
    np.testing.assert_array_equal(attribute(bpy.data.objects["Desk_hemilux"].data, "irradiance_w_m2_face"),
                                  modal_values)


@pytest.mark.parametrize("how", ["esc", "cancel button"])
def test_modal_cancel_leaves_the_scene_unchanged(started, how):
    op, rt, before = started
    assert op.modal(bpy.context, event("TIMER")) == {"RUNNING_MODAL"}
    if how == "esc":
        ret = op.modal(bpy.context, event("ESC"))
    else:
        assert bpy.ops.hemilux.cancel() == {"FINISHED"}
        ret = op.modal(bpy.context, event("TIMER"))
    assert ret == {"CANCELLED"} and not rt.running and not rt.cancel_requested
    rt.running = True  # as `before` was taken
    after = snapshot()
    rt.running = False
    assert after == before
    assert any("cancelled" in m for _, m in op.reports)
