"""Receivers split over worker processes: contiguous blocks in a spawn pool, progress through a
queue. The solver's per-receiver results do not depend on the batching, so the output equals one
worker's."""
from __future__ import annotations

import multiprocessing as mp
import os
import queue as queue_mod
import signal

import numpy as np

from ..solves.direct import compute_irradiance
from .common import jsonable

_QUEUE = None
# a pool of 2 spawned workers costs 1.4 s more than 1 process on 8 receivers (import numpy and the
# solver, receive the lamp; measured under a load average of 10 on this 2-core machine; about 0.5 s
# quiet, docs/benchmark.md section 2) and a second worker saves half of 1 to 2 ms per receiver:
# below this many receivers per worker it does not pay
MIN_RECEIVERS_PER_WORKER = 400


def worker_count(requested, receivers: int, method: str = "auto") -> int:
    """Processes to use. requested None (the default): every core, but one per
    MIN_RECEIVERS_PER_WORKER receivers at most (analytic is cheap per receiver: 4x that); a number
    given by hand is used as is (up to one per receiver)."""
    if requested is not None:
        return int(max(1, min(int(requested), receivers)))
    per = MIN_RECEIVERS_PER_WORKER * (4 if method == "analytic" else 1)
    return int(max(1, min(os.cpu_count() or 1, receivers // per)))


def _init_worker(q):
    global _QUEUE
    _QUEUE = q
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and terminates us


def _run_block(job):
    block, points, normals, kwargs = job

    def progress(done, total):
        if _QUEUE is not None:
            _QUEUE.put((block, done))
        return True

    return compute_irradiance(points=points, normals=normals, progress=progress, **kwargs)


def _merge_decisions(blocks: list) -> dict:
    """Decisions of several receiver blocks: integers (not bools) are counts over receivers and are
    summed, nested dicts merged, other equal values kept, other differing values listed per block."""
    if not blocks:
        return {}
    out = {}
    for key in dict.fromkeys(k for d in blocks for k in d):
        vals = [d.get(key) for d in blocks]
        if all(isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)) for v in vals):
            out[key] = int(sum(vals))
        elif all(isinstance(v, dict) for v in vals):
            out[key] = _merge_decisions(vals)
        elif all(jsonable(v) == jsonable(vals[0]) for v in vals):
            out[key] = vals[0]
        else:
            out[key] = {"per_block": vals}
    return out


def _merge_results(results: list):
    if len(results) == 1:
        return results[0]
    first = results[0]
    methods = sorted({r.method for r in results})
    resolutions = sorted({r.resolution for r in results}, key=lambda x: -1 if x is None else x)
    first.irradiance = np.concatenate([r.irradiance for r in results])
    first.form_factor = np.concatenate([r.form_factor for r in results])
    first.patch_irradiance_sum = np.sum([r.patch_irradiance_sum for r in results], axis=0)
    first.method = methods[0] if len(methods) == 1 else "+".join(methods)
    first.resolution = resolutions[0] if len(resolutions) == 1 else max(x for x in resolutions if x)
    first.decisions = _merge_decisions([r.decisions for r in results])
    first.seconds = float(sum(r.seconds for r in results))
    return first


def run_irradiance_blocks(emitter, points, normals, kwargs, workers: int, progress):
    """compute_irradiance over contiguous receiver blocks in a spawn pool (in-process for 1)."""
    total = len(points)
    n = max(1, min(int(workers), total))
    if n == 1:
        return compute_irradiance(emitter, points, normals, progress=progress, **kwargs)
    bounds = np.linspace(0, total, n + 1).round().astype(int)
    jobs = [(b, points[bounds[b]:bounds[b + 1]], normals[bounds[b]:bounds[b + 1]],
             dict(kwargs, emitter=emitter)) for b in range(n)]
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    done = [0] * n
    pool = ctx.Pool(n, initializer=_init_worker, initargs=(q,))
    try:
        pending = pool.map_async(_run_block, jobs, chunksize=1)
        while not pending.ready():
            try:
                block, d = q.get(timeout=0.1)
                done[block] = d
                progress(sum(done), total)
            except queue_mod.Empty:
                pass
        results = pending.get()
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()
    if sum(done) < total:
        progress(total, total)
    return _merge_results(results)


# ---------------------------------------------------------------------------------------------
# outputs
