"""`python -m solver scene SCENE.toml --out DIR [--tolerance REL] [--workers N] [--quiet]`: a whole
scene with interreflections (solves/radiosity.py; the file format is formats/scenefile.py).

Writes DIR/<name>.csv for every receiver (one row per patch centroid) and grid (one row per
point), header x,y,z,nx,ny,nz,E,E_direct,E_indirect (metres; lux when the emitters are given in
lm, else W/m2), DIR/<name>.png (unless --no-png, --png-size PX on the long side): a plan view per
receiver, in plan or in its own plane (one per facing direction, <name>-facing+x.png ..., for a
receiver with no single view such as a ring of walls; none for a curved one) and a value chart
per grid (report/pictures.py), and DIR/summary.json: unit, flux_unit, emitted_flux, absorbed_flux (object ->
flux), escaped_flux, residual_flux, balance_error, balance_standard_error, iterations, converged,
light_output_ratio, escaped_over_emitted, seconds, decisions, receivers and grids (each name,
min, mean, max, u0, ud; receivers also area and flux_received), patches, error_estimate (rms,
max relative, how, what it covers and not: radiosity.scene_error_estimate), settings, inputs.
--tolerance REL is the direct stage's target relative RMS error (the scene file's [solve] accuracy;
the option overrides it; default 0.005); [solve] tolerance stays the radiosity stopping rule.
Bad input: one `error:` line, exit 2, nothing written.
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from .. import api
from ..accuracy.resolution import DEFAULT_TOLERANCE
from .common import Console, add_picture_size, check_out_folder, check_outputs, tolerance_arg, workers_arg

NAME = "scene"


def add_parser(sub):
    p = sub.add_parser("scene", help="a scene with several emitters and interreflections",
                       description="Direct and interreflected light in a scene file (TOML).")
    p.add_argument("scene", metavar="SCENE.toml", help="the scene file")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--workers", type=workers_arg, default=os.cpu_count() or 1, metavar="N",
                   help="processes (default: all cores)")
    p.add_argument("--tolerance", type=tolerance_arg, default=None, metavar="REL",
                   help=f"target relative RMS error of the direct light (default: the scene file's [solve] "
                        f"accuracy, else {DEFAULT_TOLERANCE:g}); auto picks each lamp's resolution to meet it. "
                        "Not the file's [solve] tolerance (the radiosity stopping rule)")
    add_picture_size(p)
    p.add_argument("--no-png", action="store_true", help="no plan views or value charts")
    p.add_argument("--quiet", action="store_true", help="no progress or information on stderr")


class _Progress:
    def __init__(self, quiet):
        self.quiet, self.last, self.t0 = quiet, 0.0, time.perf_counter()

    def __call__(self, stage, done, total):
        now = time.perf_counter()
        if not self.quiet and now - self.t0 > 1.0 and (now - self.last > 1.0 or done >= total):
            self.last = now
            print(f"scene: {stage}: {done}/{total}, {now - self.t0:.0f} s", file=sys.stderr, flush=True)
        return True


def run(args, console: Console) -> int:
    scene_path = Path(args.scene)
    out = check_out_folder(args.out)
    sf = api.read_scene(scene_path, accuracy=args.tolerance, warn=console.warn)
    paths = api.scene_output_paths(sf.scene, out) + ([] if args.no_png else api.scene_picture_paths(sf.scene, out))
    check_outputs({f"output {k}": k for k in paths}, sf.inputs)
    console.info(f"scene {scene_path}: {len(sf.scene.objects)} objects, {len(sf.scene.grids)} grids, "
                 f"{args.workers} worker(s)")
    run_ = api.scene(scene=sf.scene, settings=sf.settings, workers=args.workers, progress=_Progress(args.quiet))
    console.warn_decisions(run_.result.decisions)
    files = api.scene_files(run_, out_dir=out, inputs=sf.info)
    if not args.no_png:
        files.update(api.scene_picture_files(run_, scene=sf.scene, out_dir=out, long_side_px=args.png_size,
                                             info=console.info, workers=args.workers))
    api.write_files(files)
    result = run_.result
    if not console.quiet:
        u = result.unit
        for kind, items in (("receiver", result.receivers), ("grid", result.grids)):
            for s in items:
                st = s.stats
                print(f"{kind} {s.name}: E [{u}] min {st['min']:.4g}  mean {st['mean']:.4g}  "
                      f"max {st['max']:.4g}  U0 {st['u0']:.3f}  Ud {st['ud']:.3f}")
    fu = result.flux_unit
    print(f"emitted {result.emitted_flux:.6g} {fu} = absorbed {sum(result.absorbed_flux.values()):.6g} "
          f"+ escaped {result.escaped_flux:.4g} + residual {result.residual_flux:.4g} "
          f"+ balance error {result.balance_error:.3g}; {result.iterations} iterations, {run_.seconds:.2f} s")
    est = result.error_estimate
    if est.get("rms") is not None:
        share = f"{100 * est['indirect_share']:.0f} % of E"
        if est.get("indirect_estimate") is not None:
            print(f"estimated error: RMS {100 * est['rms']:.2g} %, max {100 * est['max']:.2g} % (tolerance "
                  f"{100 * sf.settings.accuracy:g} %), the indirect part ({share}) by the exchange's levels "
                  f"(its exchange hemicube and final gather not estimated)")
        else:
            print(f"estimated error of the direct light: RMS {100 * est['rms']:.2g} %, max {100 * est['max']:.2g} % "
                  f"(tolerance {100 * sf.settings.accuracy:g} %); indirect ({share}) not estimated")
    if result.escaped_flux > 0 and result.escaped_over_emitted > 0.01:
        print(f"light output ratio: {result.light_output_ratio:.4f}")
    return 0
