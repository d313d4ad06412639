"""The solver's shared constants: user-facing defaults and ranges, the resolution ladders, the
constants of the pilot's error model, and the chunk budgets, each with its reason and how it was
measured. A tuning parameter that only one module uses stays beside its code (documented there).

Imported by every layer above core (numbers only: nothing here imports anything).
"""
from __future__ import annotations

# ---------------------------------------------------------------------------------------------
# methods, resolutions and tolerances the user can ask for

# irradiance methods (solves/direct.py, formfactors/views.py): auto picks analytic when nothing can
# hide anything, else focused with hemicubes near the lamp
METHODS = ("auto", "analytic", "hemicube", "focused", "paper", "hybrid")
ESCAPE_METHODS = ("hemicube", "hybrid", "analytic", "paper")  # solves/escape.py
PHOTOMETRY_METHODS = ("auto", "zbuffer", "analytic")  # solves/photometry.py
SYMMETRIES = ("auto", "none", "quadrant", "bilateral", "rotational")  # of a photometry table

# z-buffer resolution (pixels across a view) accepted from the user; at the top the hemicube's delta
# form factor tables are 0.2 GB each (formfactors/views.py) and one receiver peaks at 0.57 GiB
# (docs/stability.md, test_maximum_resolution_memory)
RESOLUTION_RANGE = (8, 4096)
# the fixed settings when neither a resolution nor a tolerance is given (accuracy/settings.plan)
DEFAULT_RESOLUTION = {"hemicube": 128, "paper": 128, "focused": 48, "hybrid": 64}
# focused and hybrid fall back to a hemicube of FALLBACK_FACTOR x their resolution for receivers
# within FOCUS_MIN_DISTANCE sphere radii of the lamp (measured on the spiral's near field: hemicube
# 128 gives 0.11 % RMS, 256 gives 0.03 %)
FALLBACK_FACTOR = 2
# focused view only when the receiver is this many bounding-sphere radii away (bench: at 1.6 radii
# focused 48 gave 0.92 % RMS, the 96 hemicube 0.39 %; at 2 radii 0.25 % against 0.53 %)
FOCUS_MIN_DISTANCE = 2.0
# photometry: pixels across the emitter's bounding-sphere diameter when no tolerance chooses it
# (its pixel noise there: 0.1 % RMS, 0.44 % max of I_max on the bundled lamps, bench/photometry.py
# against 256)
PHOTOMETRY_DEFAULT_RESOLUTION = 128
# photometry's Type C grid steps (degrees), the photometry command's defaults and the far field's
# table (solves/farfield.py)
DEFAULT_C_STEP_DEG, DEFAULT_GAMMA_STEP_DEG = 5.0, 2.5

# target relative RMS error the commands use when none is given: 0.5 %
DEFAULT_TOLERANCE = 0.005
# accepted tolerances (relative RMS errors); a tolerance the ladder cannot reach gives its top with
# its estimate and a warning (accuracy/search.py)
TOLERANCE_RANGE = (1e-4, 0.5)

# The fluxes and exitances the solver computes with: float64 ends at 1.8e308 and its normal numbers
# begin at 2.2e-308, and the error estimates square irradiances (a relative RMS), so the values must
# stay well inside 1e-150 .. 1e150. Irradiance, radiosity and intensity are at most about the
# emitter's exitance M (E = M F with F <= 1; I <= M A / pi) and at least M times the smallest form
# factor that matters, so bounding M to 1e-60 .. 1e60 (and the flux to 1e-30 .. 1e30) keeps every
# value and its square finite and normal with 30 orders of magnitude to spare. Outside, one error
# line instead of the NaN tables and tracebacks of issue 23 (a flux of 1e308 lm).
FLUX_RANGE = (1e-30, 1e30)  # lm or W
EXITANCE_RANGE = (1e-60, 1e60)  # lm/m2 or W/m2 over the emitter's area
# The largest coordinate a mesh or points file may hold (metres, after the unit): the form factors
# take fourth powers of distances (r^4 in a point-source term), finite in float64 up to 1e77 m, and
# 1e30 m (1e14 light-years) leaves that margin; beyond it issue 23's numpy overflow warnings and a
# silent E = 0 (a point at 1e300 m) become one error line
COORDINATE_MAX_M = 1e30

# ---------------------------------------------------------------------------------------------
# the resolution ladders the accuracy search walks (accuracy/search.py), in steps of 1.33x to 1.5x

FOCUSED_LADDER = (8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256, 384, 512, 768, 1024)
HEMICUBE_LADDER = (16, 24, 32, 48, 64, 96, 128, 192, 256, 384, 512, 768, 1024, 1536, 2048)
PHOTOMETRY_LADDER = (16, 24, 32, 48, 64, 96, 128, 192, 256, 384, 512, 768, 1024)
# the far field's intensity table (solves/farfield.table_resolution_for)
TABLE_LADDER = (64, 96, 128, 192, 256)

# ---------------------------------------------------------------------------------------------
# the pilot's error model (accuracy/search.py): the error of a z-buffered result falls as
# E(N) - E = C N^-p with N the resolution (Richardson 1911; p is about 1.5 for edge aliasing)

# error at N = RICHARDSON_K x the relative difference between N/2 and N. For E(N) = E + C N^-p the
# Richardson step gives 1 / (2^p - 1) = 0.55 at p = 1.5 if the error were systematic, and
# 1 / sqrt(1 + 2^2p) = 0.33 if it were random between resolutions; measured on the zoo (8 lamps,
# 81 desk points, N = 24..64 against focused 256; bench/accuracy.py): 0.22 .. 0.54, mean 0.35. The
# photometry table's pilot uses the same step (its offset pixel grids make the error random between
# resolutions; tests/test_photometry_tolerance.py checks it against resolution 512)
RICHARDSON_K = 0.5
# orders used to extrapolate from the pilot's N to another resolution, each in the conservative
# direction (measured on the zoo between 16, 32 and 64: 0.95 .. 1.76)
ORDER_DOWN, ORDER_UP = 1.75, 1.25
ORDER_RANGE = (1.0, 2.0)  # a measured order (between two pilots) is clamped to this
MAX_PILOTS = 3  # pilots per search (per group of receivers, per photometry table)

# ---------------------------------------------------------------------------------------------
# cost models (no wall-clock time enters a decision that changes a number)

# cost of a (view, triangle) pair of the z-buffer ~ 1 + s^2 / PIXEL_PAIR_COST, s the triangle's side
# in pixels: the set-up, plus the candidate pixels of its box. Measured marginal cost of a coarse
# mesh over the fine one (bench/marginal.py, desk 21 x 21, with and without, load ~3) and the model
# at K = 6: spiral_2p5_open 4 pixels at 64 1.05 (0.88), stick_4u_open_fine 3 pixels at 64 0.62
# (0.67) and 2 at 48 0.80 (0.83), spiral_3t_p22_open_fine 3 at 48 0.50 (0.43), spiral_2p5 3 at 48
# 0.75 (0.71), spiral_3t_p26 3 at 48 0.83 (0.66); K = 4 fits as well on average but ranks the
# stick's two wrongly. Used by accuracy/lod.py and solves/farfield.py
PIXEL_PAIR_COST = 6.0
# the far field's cost model (solves/farfield.py): a table direction (an orthographic view) costs
# FAR_DIRECTION_COST x the pairs of its view, an analytic receiver FAR_ANALYTIC_COST pairs per
# emitter triangle, a focused receiver the pairs of its view (one pair each: the unit). Measured
# once, in two runs of bench/far_field_cost.py --repeat 3 on this 2-core machine at load average
# 11-13 (other jobs; only ratios within one run enter the model), on the bundled spiral and 3U
# stick, the coarse 2U stick and spiral_3t_p22_open_fine, focused 32-192, tables 64-256: a table
# direction's pair over a focused receiver's (ratio of the medians) 1.31 and 1.38; each direction
# within 0.66-1.54x of the model, the receivers within 0.5-2.4x (the coarse stick's sub-millisecond
# receivers scatter most); analytic on closed cylinders of 64-1024 triangles 5.9-8.8 pairs per
# (receiver, triangle). Far receivers by hemicube (5 views of the triangles, no pixel term): 0.42-
# 1.10x of the model
FAR_DIRECTION_COST = 1.3
FAR_ANALYTIC_COST = 7.0

# ---------------------------------------------------------------------------------------------
# chunk budgets: how much is rasterised at once. Each counts (view, triangle) pairs, a hemicube
# receiver being 5 views and a focused or orthographic one 1; each was chosen for its own loop

# direct irradiance (solves/direct.py), receivers per chunk = this / (views x triangles): larger
# chunks fall out of the CPU caches (measured: 2.2 ms per receiver at 4-8 receivers of 8k
# triangles, 4.6 ms at 16 or more; focused view, one view per receiver)
DIRECT_PAIR_BUDGET = 50_000
# the scene's exchange rows (formfactors/itembuffer.py: patch hemicubes, at most 64 rows per chunk);
# no measurement is written down for it
EXCHANGE_PAIR_BUDGET = 100_000
# orthographic photometry views (formfactors/ortho.py), one per direction
ORTHO_PAIR_BUDGET = 400_000

# ---------------------------------------------------------------------------------------------
# global lines (formfactors/lines.py): the lamp side of a scene's balance and a lamp's exchange with
# itself (solves/radiosity/lamp_side.py). Measured on the bundled spiral (8,224 triangles) against
# the photon tracer of bench/lamp_reflect.py (efficiency 0.59811 / 0.69238 / 0.81595 +- 0.0005 at
# rho 0 / 0.5 / 0.8): 64 x 64 gives -0.0009 / -0.0021 at rho 0.5 / 0.8 in 0.5 s CPU; 128 x 64
# +-0.0001 / -0.0002 / -0.0010 in 1.0 s; 128 x 128 +-0.0001 / +0.0003 / -0.0002 in 3.1 s
# (bench/lamp_reflect.py --lines 64:64,128:64,128:128)
LINE_DIRECTIONS = 128  # hemisphere directions; each view serves d and -d
LINE_PIXELS = 64  # pixels across the lamp's bounding sphere
