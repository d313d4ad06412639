"""Stage 5, exchange: the form-factor rows of the shooting patches, and progressive shooting.

Per shooting patch i (rho_i > 0) a row F(i -> j) over all exchange patches from an item buffer
(formfactors/itembuffer.py: a hemicube at i's centroid whose pixels carry patch ids and exact delta
form factors, summing to 1), or, when no object can block any patch-to-patch ray, the exact analytic
point-to-triangle factors. Progressive-refinement shooting in Jacobi form, exactly
energy-conserving: unshot flux U_i = rho_i Phi_direct_i; each iteration received R_j = sum_i U_i
F_ij, absorbed += (1 - rho_j) R_j, escaped += sum_i U_i (1 - sum_j F_ij) (back-side hits are
absorbed by their object), U <- rho R; stop when sum U < tolerance x emitted or after
max_iterations; the remainder is the residual flux. Rows are stored sparse (float32 values, int32
columns) up to memory_budget_bytes; rows beyond it are recomputed every iteration. Conservation per
iteration is exact to float64 rounding (the escaped term uses the stored rows' own sums). A lamp
that only absorbs and blocks is a coarse stand-in in the rows far from it (standin.py).
Yields ("form factors", done, total) and ("iteration N", N, max_iterations).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ...core.geometry import can_block
from ...core.pool import split_blocks
from ...formfactors.itembuffer import chunk_size, object_rows, targets_context
from .lamp_rows import lamp_shooter, shoot_lamp
from . import levels
from .direct import patch_accuracy
from .gather import GatherJob, gather_job, level_gather_at
from .levels import EXCHANGE_SHARE, ORDER, PROBE_PATCHES, coarse_level, effective_size, level_factors, level_members, \
    reconstruct, richardson
from .standin import coarse_rows, row_targets, stand_in_decisions, stand_ins

EXCHANGE_RESOLUTION = 64  # patch-to-patch hemicube (bench/radiosity.py: ladder in docs/radiosity.md)


class RowsJob(NamedTuple):
    points: np.ndarray  # (R, 3) shooting patch centroids, offset
    normals: np.ndarray
    targets: object  # itembuffer.Targets
    cull: np.ndarray  # (T,) back faces never visible
    obj: np.ndarray  # (T,) object per target triangle
    n_obj: int
    n: int  # hemicube resolution
    analytic: bool
    columns: np.ndarray | None = None  # (T,) exchange patch per target triangle (stand-ins)


class SparseRows(NamedTuple):
    data: np.ndarray  # float32 factors, row by row
    cols: np.ndarray  # int32 exchange patch of each
    lengths: np.ndarray  # (R,) entries per row
    rowsum: np.ndarray  # (R,) float64 sums of the stored float32 values
    back: np.ndarray  # (R, n_obj) back-side factors per object
    sky: np.ndarray  # (R,) 1 - rowsum - back: what escapes


class RowBlocks(NamedTuple):
    jobs: list  # RowsJob per block
    bounds: np.ndarray  # (B + 1,) block i holds rows bounds[i]:bounds[i + 1]
    shooters: np.ndarray  # exchange patch of each row (grouped by which stand-ins they use)
    coarse: dict  # emitter index -> (coarse (R,), f (R,)) of its stand-in, in row order


@dataclass(frozen=True)
class StoredRows:
    """What the final gather reuses: the stored blocks and how to compute the others."""
    blocks: dict  # block index -> SparseRows, the blocks kept in memory
    shooters: np.ndarray  # exchange patch of each row
    bounds: np.ndarray  # (B + 1,)
    targets: object  # itembuffer.Targets of every exchange patch (fine meshes)
    cull: np.ndarray  # (n_ex,) per patch: back face never visible
    n_obj: int
    resolution: int
    analytic: bool


@dataclass(frozen=True)
class Shot:
    received: np.ndarray  # (n_ex,) flux received in all bounces
    absorbed: np.ndarray  # (n_ex,) ... and absorbed, front sides
    back_absorbed: np.ndarray  # (n_obj,) absorbed on back sides
    escaped: float
    iterations: int
    unshot: np.ndarray  # (n_ex,) what is left to shoot


@dataclass(frozen=True)
class Exchange:
    shot: Shot  # at the reported patches (every exchange patch of Members)
    residual: float
    converged: bool
    rows: StoredRows | None  # None: no exchange (no indirect light)
    decisions: dict | None  # decisions["exchange"]; None: no exchange
    level_gather: LevelGather | None = None  # a coarser level ran: its patches and radiosity, which the
    # receivers' patches gather from (gather.py)
    grid_indirect: np.ndarray | None = None  # the levels' last probe: E_indirect at the grid points from shot


class LevelGather(NamedTuple):
    """What the receivers' patches gather from when the exchange ran on a coarser level: its patches
    as item-buffer targets (every lamp that only absorbs as its stand-in) and their radiosity."""
    targets: object  # itembuffer.Targets
    cull: np.ndarray  # (T,)
    obj: np.ndarray  # (T,)
    b: np.ndarray  # (T,) radiosity per target triangle (front side, reflected light only)
    bare: LevelGather | None = None  # the same without the stand-ins (None: no lamp only absorbs)
    spheres: tuple = ()  # (centre, radius) of each stand-in: a bound on what it hides (gather.py)


def rows_job(job: RowsJob) -> SparseRows:
    """A block of rows as SparseRows (columns mapped through job.columns when given)."""
    points, normals, ctx, cull, obj, n_obj, n, analytic, col_map = job
    parts = []
    size = chunk_size(ctx.n_emit, analytic)
    for s in range(0, len(points), size):
        f, back = object_rows(points[s:s + size], normals[s:s + size], ctx, cull, obj, n_obj, n, analytic)
        rr, cc = np.nonzero(f)
        data = f[rr, cc].astype(np.float32)
        cc = cc if col_map is None else col_map[cc]
        lengths = np.bincount(rr, minlength=len(f))
        rowsum = np.bincount(rr, weights=data.astype(np.float64), minlength=len(f))
        sky = 1.0 - rowsum - back.sum(1)
        parts.append((data, cc.astype(np.int32), lengths, rowsum, back, sky))
    return SparseRows(*(np.concatenate([p[k] for p in parts]) for k in range(6)))


def exchange_stage(s, d, m, lamp, settings, workers, runner):
    """Stage 5 (module docstring); d, m, lamp: Direct, Members, LampSide. Yields progress, returns
    Exchange. With an accuracy, the exchange runs on coarser patches than the reported ones when the
    budget allows (levels.py, _by_levels)."""
    n_obj = len(s.objs)
    if not (s.indirect and len(m.shooters) and m.u0.sum() > 0):
        nothing = Shot(np.zeros(m.n_ex), np.zeros(m.n_ex), np.zeros(n_obj), 0.0, 0, m.u0.copy())
        residual = float(nothing.unshot.sum())
        return Exchange(nothing, residual, residual < settings.tolerance * s.total_emitted, None, None)
    ex_res = settings.exchange_resolution or EXCHANGE_RESOLUTION
    analytic, dec = _form_factor_choice(s, m, ex_res)
    standins = stand_ins(s.objs, s.emit_idx, m.include, s.rho_eff, settings)
    factors, why = level_factors(s, m, settings, levels.LEVEL)
    fine_targets = targets_context(m.pat.corners)
    level_gather = grid_indirect = None
    if factors:
        shot, run, dec_levels, level_gather, grid_indirect = yield from _by_levels(
            s, d, m, lamp, standins, analytic, ex_res, factors, settings, workers, runner)
        dec["levels"] = dict(dec_levels, plan=why)
    else:
        dec["levels"] = {"plan": why}
        run = yield from _run(s, d, m, lamp, standins, analytic, ex_res, settings, workers, runner)
        shot = run.shot
    dec.update(run.decisions)
    fine = run.factor == 1
    residual = float(shot.unshot.sum())
    rows = StoredRows(blocks=run.stored if fine else {}, shooters=run.plan.shooters if fine else np.zeros(0, int),
                      bounds=run.plan.bounds if fine else np.zeros(1, int), targets=fine_targets,
                      cull=s.closed_obj[m.pat.obj], n_obj=n_obj, resolution=ex_res, analytic=analytic)
    return Exchange(shot, residual, residual < settings.tolerance * s.total_emitted, rows, dec,
                    level_gather=level_gather, grid_indirect=grid_indirect)


class Run(NamedTuple):
    shot: Shot  # at the level's patches
    plan: RowBlocks
    stored: dict
    decisions: dict
    factor: int  # the level's patch size over the reported one (1: the reported patches)


def _run(s, d, m, lamp, standins, analytic, ex_res, settings, workers, runner, factor=1, direct=None):
    """Rows and shooting on the patches of m (Members, the reported ones or a level's); returns Run."""
    reflecting = [e for e in s.emit_idx if s.include[e]]
    if direct is None:
        direct = {e: np.concatenate([d.per_emitter[s.objs[e].name][:s.n_pat] * m.pat.areas[:s.n_pat],
                                     np.zeros(m.n_ex - s.n_pat)]) for e in reflecting}
    lamps = {e: lamp_shooter(s, m, e, lamp.lamps[e], ex_res, direct[e]) for e in reflecting}
    dec = {}
    if lamps:
        dec["reflecting_lamps"] = {s.objs[e].name: ls.decisions for e, ls in lamps.items()}
    shooters = m.shooters[~np.isin(m.pat.obj[m.shooters], reflecting)]
    plan = _row_blocks(s, m, shooters, standins, analytic, ex_res, workers, settings.tolerance)
    stored, used = yield from _store_rows(plan, settings, runner)
    streamed = [i for i in range(len(plan.jobs)) if i not in stored]
    b_rows = plan.bounds
    dec["rows_memory_bytes"] = int(used)
    dec["rows_stored"] = int(sum(b_rows[j + 1] - b_rows[j] for j in stored))
    dec["rows_recomputed_per_iteration"] = int(sum(b_rows[j + 1] - b_rows[j] for j in streamed))
    dec["dense_float64_would_be_mb"] = 8.0 * m.n_ex * m.n_ex / 1e6
    shot = yield from _shoot(s, m, plan, stored, streamed, lamps, settings, runner)
    if standins:
        dec["stand_ins"] = stand_in_decisions(s.objs, standins, plan.coarse, m.pat, plan.shooters, m.phi_d,
                                              shot.received)
    return Run(shot, plan, stored, dec, factor)


def _by_levels(s, d, m, lamp, standins, analytic, ex_res, factors, settings, workers, runner):
    """The exchange on levels from coarse to fine (levels.py) until the finer of two successive ones
    has a Richardson estimate (levels.richardson, Richardson 1911) within the exchange's share of the
    accuracy where E is reported (RMS of the change in E_indirect relative to E): at the grid points,
    gathered from each level's radiosity reconstructed on the reported patches; without grid points,
    at a sample of the receivers' patches gathered as they would be from that level (_PatchProbe), the
    pilot's two levels only, its estimate extrapolated when the reported patches run (levels._pilot).
    The finer is kept. Returns (shot at the reported patches, the last Run, decisions, its LevelGather
    or None at the reported patches, the last probe's E_indirect at the grid points or None)."""
    budget = EXCHANGE_SHARE * settings.accuracy
    probe = _probe(s, d, m, _reported(s), ex_res, analytic, workers, settings) if len(factors) > 1 or s.grids \
        else None
    prev_e, prev_h, steps, run, shot, lg, e_ind = None, None, [], None, None, None, None
    for f in factors:
        lv = coarse_level(s, f) if f > 1 else None
        h = lv.effective_size_m if lv else effective_size(s, 1)
        lm, direct = level_members(s, d, m, lv) if lv else (m, None)
        run = yield from _run(s, d, lm, lamp, standins, analytic, ex_res, settings, workers, runner, f, direct)
        shot = to_fine(s, m, lv, run.shot) if lv else run.shot
        lg = level_gather(s, lm, run.shot, standins) if lv and probe is not None and not probe.grid else None
        step = {"factor": f, "effective_patch_m": h, "shooting_patches": int(len(lm.shooters)),
                "patches": int(lm.n_ex)}
        steps.append(step)
        if probe is None:
            break
        if lv is None and not probe.grid:  # the pilot ended above the budget: its estimate, extrapolated
            if prev_e is not None and "estimate" in steps[-2]:
                scale = (h / prev_h) ** ORDER
                step.update(estimate=steps[-2]["estimate"] * scale, estimate_max=steps[-2]["estimate_max"] * scale,
                            estimate_from=f"the pilot's last estimate x (h / h_prev)^{ORDER:g}")
            break
        e_ind = yield from probe.indirect(shot, lg, runner)
        if prev_e is not None:
            rel = (e_ind - prev_e) / np.maximum(probe.e_dir + e_ind, 1e-300)
            step["difference_rms"] = float(np.sqrt(np.mean(rel ** 2)))
            step["difference_max"] = float(np.abs(rel).max())
            step["estimate"] = richardson(step["difference_rms"], prev_h, h)
            step["estimate_max"] = richardson(step["difference_max"], prev_h, h)
            if step["estimate"] <= budget:
                break
        prev_e, prev_h = e_ind, h
    dec = {"budget": budget, "measured_at": probe.where if probe else None,
           "max_over_a_sample": bool(probe is not None and probe.sampled), "rule": (
        f"levels of {factors} x the objects' patch size, coarse to fine, until the finer of two successive "
        f"ones has an estimated error of at most the exchange's share {EXCHANGE_SHARE:g} x accuracy: their "
        f"difference (RMS over {probe.where if probe else 'the points'} of the change in E_indirect relative "
        f"to E) x h2^p / (h1^p - h2^p), p = {ORDER:g}, h the levels' effective patch sizes (Richardson 1911); "
        "the finer is kept" + ("" if probe is None or probe.grid else
                               "; otherwise the reported patches, the estimate scaled by (h / h_prev)^p")),
        "steps": steps, "chosen_factor": run.factor, "estimate": steps[-1].get("estimate"),
        "estimate_max": steps[-1].get("estimate_max")}
    if lg is None and run.factor > 1:
        lg = level_gather(s, lm, run.shot, standins)
    return shot, run, dec, lg, (e_ind if probe is not None and probe.grid else None)


def level_gather(s, lm, shot: Shot, standins) -> LevelGather:
    """LevelGather of a level's Members lm and its Shot (level space)."""
    tgt = row_targets(lm.pat, s.closed_obj, list(standins), standins)
    b = lm.pat.rho * (lm.phi_d + shot.received) / lm.pat.areas
    b = b if tgt.columns is None else b[tgt.columns]
    if not standins:
        return LevelGather(tgt.targets, tgt.cull, tgt.obj, b)
    keep = ~np.isin(tgt.obj, list(standins))
    bare = LevelGather(targets_context(tgt.targets.emit_corners[keep] + tgt.targets.offset, tgt.targets.offset),
                       tgt.cull[keep], tgt.obj[keep], b[keep])
    spheres = tuple((si.centre, si.radius) for si in standins.values())
    return LevelGather(tgt.targets, tgt.cull, tgt.obj, b, bare, spheres)


@dataclass(frozen=True)
class _Probe:
    """Where _by_levels compares the levels with grid points: each level's radiosity on the reported
    patches (the shot reconstructed, to_fine) gathered at the grid points (gather.gather_job)."""
    where: str
    e_dir: np.ndarray
    jobs: list  # GatherJob per block without b
    bounds: np.ndarray
    m: object
    grid: bool = True
    sampled: bool = False  # every grid point is probed

    def indirect(self, shot, lg, runner):
        b = self.m.pat.rho * (self.m.phi_d + shot.received) / self.m.pat.areas
        out = np.zeros(self.bounds[-1])
        for i, res in runner.run(gather_job, [j._replace(b=b) for j in self.jobs]):
            out[self.bounds[i]:self.bounds[i + 1]] = res
        yield "final gather", int(self.bounds[-1]), int(self.bounds[-1])
        return out


@dataclass(frozen=True)
class _PatchProbe:
    """... without grid points: a seeded sample of the receivers' patches (levels.PROBE_PATCHES), each
    level's E_indirect there gathered from its LevelGather as the patches would be (gather.level_gather_at)."""
    where: str
    e_dir: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    accuracy: float
    n_obj: int
    analytic: bool
    workers: int
    sampled: bool  # fewer patches probed than reported
    grid: bool = False

    def indirect(self, shot, lg, runner):
        out, _ = yield from level_gather_at(lg, self.points, self.normals, self.e_dir, self.accuracy, self.n_obj,
                                            self.analytic, self.workers, runner)
        return out


def _probe(s, d, m, report, ex_res, analytic, workers, settings):
    if not s.grids:
        pick = report if len(report) <= PROBE_PATCHES else \
            report[np.sort(np.random.default_rng(0).choice(len(report), PROBE_PATCHES, replace=False))]
        acc = patch_accuracy(s, settings) or settings.accuracy
        where = (f"{len(pick)} of the receivers' {len(report)} patches (a seeded sample)" if len(pick) < len(report)
                 else f"all {len(pick)} of the receivers' patches")
        return _PatchProbe(where, d.e_dir[pick], m.p_off[pick], m.pat.normals[pick], acc, len(s.objs), analytic,
                           workers, sampled=len(pick) < len(report))
    gp = np.concatenate(s.grid_pts)
    gn = np.concatenate([g.normals for g in s.grids])
    tg = targets_context(m.pat.corners)
    b = split_blocks(len(gp), workers)
    jobs = [GatherJob(gp[b[i]:b[i + 1]], gn[b[i]:b[i + 1]], tg, s.closed_obj[m.pat.obj], m.pat.obj, len(s.objs),
                      ex_res, analytic, None) for i in range(len(b) - 1)]
    return _Probe("the grid points", d.e_dir[s.n_pat:], jobs, np.asarray(b), m)


def to_fine(s, m, lv, shot: Shot) -> Shot:
    """A level's Shot on the reported patches (levels.reconstruct; the joined lamps as they were):
    each cluster's received flux and its unshot flux (by area) go to its fine patches, every total
    kept."""
    n, nc = s.n_pat, len(lv.pat.areas)
    received = np.concatenate([reconstruct(lv, m.pat, shot.received[:nc], n), shot.received[nc:]])
    a_f = m.pat.areas[:n]
    a_c = np.bincount(lv.cluster, weights=a_f, minlength=nc)
    unshot = np.concatenate([shot.unshot[:nc][lv.cluster] * a_f / a_c[lv.cluster], shot.unshot[nc:]])
    return Shot(received=received, absorbed=(1.0 - m.pat.rho) * received, back_absorbed=shot.back_absorbed,
                escaped=shot.escaped, iterations=shot.iterations, unshot=unshot)


def _reported(s):
    """The stage-1 patches whose E is reported (receivers'), or all of them when there are none."""
    recv = [k for k, o in enumerate(s.objs) if o.role == "receiver"]
    idx = np.nonzero(np.isin(s.pat.obj, recv))[0]
    return idx if len(idx) else np.arange(s.n_pat)


def _form_factor_choice(s, m, ex_res):
    """(analytic, the exchange's first decisions): analytic rows when no object in the exchange can
    block a ray between two result points."""
    objs = s.objs
    pts_for_test = np.concatenate([m.p_off] + s.grid_pts) if s.grid_pts else m.p_off
    blockers = [objs[k].name for k in range(len(objs)) if m.include[k]
                and can_block(objs[k].mesh, pts_for_test, 0.5 * s.d_off)]
    analytic = not blockers
    return analytic, {
        "patches": m.n_ex, "shooting_patches": int(len(m.shooters)),
        "form_factors": ("analytic (exact point-to-triangle): no object can block a patch-to-patch ray"
                         if analytic else f"hemicube item buffer {ex_res}: "
                         f"{', '.join(blockers)} can block"),
        "resolution": None if analytic else ex_res}


def _row_blocks(s, m, shooters, standins, analytic, ex_res, workers, tolerance) -> RowBlocks:
    """The shooting rows grouped by which lamps they see as stand-ins (coarse_rows), cut into blocks."""
    if not len(shooters):
        return RowBlocks(jobs=[], bounds=np.zeros(1, dtype=int), shooters=shooters, coarse={})
    sp, sn = m.p_off[shooters], m.pat.normals[shooters]
    # row weights: the first bounce, plus a uniform share of it for rows in the lamps' shadow
    first = np.asarray(s.include)[m.pat.obj]  # the patches in the exchange from the start
    w = m.u0[shooters] + m.pat.rho[shooters] * m.pat.areas[shooters] * m.u0.sum() / m.pat.areas[first].sum()
    coarse = {e: coarse_rows(sp, sn, w, si.centre, si.radius, tolerance / len(standins))
              for e, si in standins.items()}
    lamps = list(standins)
    mask = np.column_stack([coarse[e][0] for e in lamps]) if lamps else np.zeros((len(sp), 1), bool)
    keys, grp = np.unique(mask, axis=0, return_inverse=True)
    grp = np.asarray(grp).ravel()
    order = np.argsort(grp, kind="stable")
    shooters, sp, sn, grp = shooters[order], sp[order], sn[order], grp[order]
    coarse = {e: (c[order], f[order]) for e, (c, f) in coarse.items()}
    jobs, bounds = [], [0]
    for g, key in enumerate(keys):
        lo, hi = int(np.searchsorted(grp, g)), int(np.searchsorted(grp, g, side="right"))
        tgt = row_targets(m.pat, s.closed_obj, [e for e, c in zip(lamps, key) if c], standins)
        b = lo + split_blocks(hi - lo, workers, max(1, round(8 * (hi - lo) / len(sp))))
        for i in range(len(b) - 1):
            jobs.append(RowsJob(sp[b[i]:b[i + 1]], sn[b[i]:b[i + 1]], tgt.targets, tgt.cull, tgt.obj, len(s.objs),
                                ex_res, analytic, tgt.columns))
            bounds.append(int(b[i + 1]))
    return RowBlocks(jobs=jobs, bounds=np.array(bounds), shooters=shooters, coarse=coarse)


def _store_rows(plan: RowBlocks, settings, runner):
    """Compute every block once; keep them while memory_budget_bytes allows. Returns (stored, bytes)."""
    stored, used, rows_done = {}, 0, 0
    for i, blk in runner.run(rows_job, plan.jobs):
        size = blk.data.nbytes + blk.cols.nbytes
        if used + size <= settings.memory_budget_bytes:
            stored[i] = blk
            used += size
        rows_done += int(plan.bounds[i + 1] - plan.bounds[i])
        yield "form factors", rows_done, len(plan.shooters)
    return stored, used


def _shoot(s, m, plan: RowBlocks, stored, streamed, lamps, settings, runner):
    """Jacobi shooting (module docstring), the streamed blocks recomputed every iteration; the
    reflecting lamps' patches shoot through their LampShooters (lamp_rows.py)."""
    pat, n_ex = m.pat, m.n_ex
    received, absorbed, back_abs = np.zeros(n_ex), np.zeros(n_ex), np.zeros(len(s.objs))
    escaped, iterations = 0.0, 0
    u = m.u0.copy()
    while u.sum() >= settings.tolerance * s.total_emitted and iterations < settings.max_iterations:
        us = u[plan.shooters]
        r = np.zeros(n_ex)
        blks = dict(stored)
        if streamed:
            for i, blk in runner.run(rows_job, [plan.jobs[j] for j in streamed]):
                blks[streamed[i]] = blk
        for i in sorted(blks):  # in job order, whatever order the pool finished them in: the sums then
            data, cols, lengths, rowsum, bk, sky = blks[i]  # do not depend on the number of workers
            ub = us[plan.bounds[i]:plan.bounds[i + 1]]
            r += np.bincount(cols, weights=data * np.repeat(ub, lengths), minlength=n_ex)
            escaped += float(ub @ sky)
            back_abs += ub @ bk
        for e in sorted(lamps):
            rl, al, el = shoot_lamp(lamps[e], u, pat.obj, len(s.objs))
            r += rl
            back_abs += al
            escaped += el
        received += r
        absorbed += (1.0 - pat.rho) * r
        u = pat.rho * r
        iterations += 1
        yield f"iteration {iterations}", iterations, settings.max_iterations
    return Shot(received=received, absorbed=absorbed, back_absorbed=back_abs, escaped=escaped,
                iterations=iterations, unshot=u)
