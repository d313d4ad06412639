"""Scene radiosity: many emitters, every surface shadows and reflects, with an energy balance.

    result = solve_scene(scene, SolveSettings(...), progress=None, workers=1) -> SceneResult
    for stage, done, total in scene_steps(scene, settings, workers): ...   (generator form; its
        return value, StopIteration.value, is the SceneResult; progress(stage, done, total)
        returning False in solve_scene cancels with Cancelled)

The scene model is solver/core/scene.py. driver.py runs seven stages, one module each; each returns
a frozen dataclass of its outputs, the next ones read them, and their decisions end up in
result.decisions (results.py):

1. patches.py, patches_stage -> Setup: every object in the exchange from the start (non-emitters,
   emitters that reflect) cut into patches; result points (patch centroids, grid points) offset
   OFFSET_REL scene radii along their normal.
2. direct.py, direct_stage -> Direct: E_direct at every point, per emitter (compute_irradiance with
   every other object that can block as occluder; settings.accuracy: its target error), with each
   emitter's decisions and error estimate (an emitter's own patches excepted). Progress "far
   field", "direct".
3. lamp_side.py, lamp_side_stage -> LampSide: per emitter, from every one of its patches, the
   fractions of its light that strike itself (which of its patches), each object (front or back
   side) and nothing (escaped directly): global lines (formfactors/lines.py), or exact factors
   when nothing can block. Progress "lamp balance".
4. membership.py, membership_stage -> Members: an emitter without reflectance joins the exchange as
   an absorber and blocker when its bounding sphere may intercept `tolerance` of the first bounce;
   the first bounce (direct flux per patch, scaled to the lamp side's flux: per object in the
   lamp's near field, one factor elsewhere; unshot flux, shooting patches); an emitter that
   reflects takes its own light on itself from the lamp side.
5. exchange.py, exchange_stage -> Exchange: form-factor rows of the shooting patches (item buffers,
   or exact analytic factors when nothing can block; stand-ins for absorbing lamps far from a row,
   standin.py) and Jacobi shooting, exactly energy-conserving; an emitter that reflects shoots
   through the lamp side's lines (lamp_rows.py). With an accuracy and grid points it runs on
   coarser patches first, as far as the accuracy's share allows (levels.py: the search, declined
   when it would cost more than it saves). Progress "form factors", "iteration N".
6. gather.py, gather_stage -> Gather: E_indirect at receiver patches and grid points by a final
   gather sum_j B_j F(x -> j) (the receivers' patches from the coarser level when one ran); small
   bright patches by focused views. Progress "final gather", "bright gather".
7. balance.py, balance_stage -> Balance: emitted = sum of absorbed per object + escaped + residual
   + balance_error (rounding: the first bounce carries the lamp side's flux); light_output_ratio = escaped / bare-lamp
   flux; escaped_over_emitted.

settings.py validates the settings (check_settings); results.py assembles the SceneResult and its
error_estimate (scene_error_estimate). Elsewhere: the item buffer is formfactors/itembuffer.py, the
process pool core/pool.py, the geometric predicates core/geometry.py, the vertex clustering of the
stand-ins core/simplify.py.
"""
from __future__ import annotations

from .direct import direct_job
from .driver import scene_steps, solve_scene
from .exchange import EXCHANGE_RESOLUTION
from .patches import OFFSET_REL
from .results import SceneResult, SurfaceResult, scene_error_estimate
from .settings import check_settings

__all__ = ["EXCHANGE_RESOLUTION", "OFFSET_REL", "SceneResult", "SurfaceResult", "check_settings",
           "scene_error_estimate", "direct_job", "scene_steps", "solve_scene"]
