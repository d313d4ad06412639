"""The scene solve, stage by stage (the package docstring describes each stage)."""
from __future__ import annotations

import time

from ...core.pool import Runner
from ...core.scene import Scene, SolveSettings, validate_scene
from ...core.steps import drive
from .balance import balance_stage
from .direct import direct_stage
from .exchange import exchange_stage
from .gather import gather_stage
from .lamp_side import lamp_side_stage
from .luminaires import optical_scene_steps
from .membership import membership_stage
from .patches import patches_stage
from .results import SceneResult, scene_result
from .settings import check_settings


def solve_scene(scene: Scene, settings: SolveSettings | None = None, progress=None, workers: int = 1) -> SceneResult:
    """Solve a scene (the package docstring). progress(stage, done, total) returning False
    cancels (raises Cancelled); workers > 1 spreads each stage over a spawn process pool (the
    numbers equal one worker's)."""
    return drive(scene_steps(scene, settings, workers), progress)


def scene_steps(scene: Scene, settings: SolveSettings | None = None, workers: int = 1):
    """Generator form of solve_scene: yields (stage, done, total); returns the SceneResult.
    Closing the generator (cancel) terminates the worker processes."""
    runner = Runner(workers)
    try:
        return (yield from _scene_steps(scene, settings, workers, runner))
    finally:
        runner.close()


def _scene_steps(scene, settings, workers, runner):
    t0 = time.perf_counter()
    settings = check_settings(settings or SolveSettings())
    validate_scene(scene)
    if scene.has_optics:  # mirrors and covers: luminaires.py (a scene without them never goes there)
        return (yield from optical_scene_steps(scene, settings, workers, runner, t0))
    s = patches_stage(scene, settings)  # 1. patches and result points
    d = yield from direct_stage(s, settings, workers, runner)  # 2. E_direct per emitter
    lamp = yield from lamp_side_stage(s, d, workers, runner)  # 3. where each lamp's light goes first
    m = membership_stage(s, d, lamp, settings)  # 4. lamps that join the exchange; the first bounce
    x = yield from exchange_stage(s, d, m, lamp, settings, workers, runner)  # 5. rows and shooting
    g = yield from gather_stage(s, d, m, x, settings, workers, runner)  # 6. E_indirect at the points
    b = balance_stage(s, m, lamp, x)  # 7. absorbed, escaped, residual, balance error
    return scene_result(scene, s, d, m, lamp, x, g, b, seconds=time.perf_counter() - t0)
