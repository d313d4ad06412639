"""A process pool that yields as blocks finish, for the generator stages of a solve.

    runner = Runner(workers)                      # one spawn pool kept for the whole solve
    for i, result in runner.run(fn, jobs): ...    # (index, fn(job)) as jobs finish
    runner.close()                                # terminates the pool (cancel, end of solve)
    bounds = split_blocks(n_items, workers)       # block boundaries for a stage's items

With workers <= 1 the jobs run in this process, in order, in blocks of SERIAL_BLOCK items, so that
a generator stage yields (and Blender's Cancel works) often. fn and its jobs go to spawn processes:
fn must be a module-level function and every job must pickle (named tuples of arrays).
"""
from __future__ import annotations

import contextlib
import multiprocessing as mp
import signal
import threading

import numpy as np

SERIAL_BLOCK = 256  # items per block in one process, so that the generator yields (and Cancel works) often


def split_blocks(n_items: int, workers: int, per_worker: int = 4) -> np.ndarray:
    """Block boundaries (k + 1,): workers x per_worker blocks, or blocks of SERIAL_BLOCK in one process."""
    k = workers * per_worker if workers > 1 else -(-n_items // SERIAL_BLOCK)
    k = max(1, min(n_items, k))
    return np.linspace(0, n_items, k + 1).round().astype(int)


@contextlib.contextmanager
def sigint_blocked():
    """SIGINT blocked in this thread for the block (pthread_sigmask; the main thread only, POSIX
    only), then unblocked: a Ctrl-C that arrived meanwhile is delivered then, not lost. Processes
    and threads started inside inherit the blocked mask (across fork and exec), so they never see
    a terminal's Ctrl-C, which reaches the whole process group: a worker still importing numpy
    printed a KeyboardInterrupt traceback (issue 23). This process handles Ctrl-C and ends its
    workers."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        if signal.SIGINT not in previous:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def spawn_pool(processes: int, initializer=None, initargs=()):
    """A "spawn" process pool whose workers (and helper threads) never see SIGINT (sigint_blocked).
    A Ctrl-C held back while the pool started is delivered as the block ends: the pool is then
    terminated here, before the interrupt propagates (left behind, its workers lost their pipes
    when this process exited and printed tracebacks)."""
    pool = None
    try:
        with sigint_blocked():
            pool = mp.get_context("spawn").Pool(processes, initializer=initializer, initargs=initargs)
    except BaseException:
        if pool is not None:
            pool.terminate()
            pool.join()
        raise
    return pool


class Runner:
    """Runs jobs in-process (workers <= 1) or in one spawn process pool kept for the whole solve;
    run(fn, jobs) yields (index, result) as jobs finish. close() terminates the pool."""

    def __init__(self, workers: int):
        self.workers = max(1, int(workers))
        self.pool = None

    def run(self, fn, jobs, inline: bool = False):
        """(index, fn(job)) as the jobs finish; inline: in this process unless the pool already runs
        (for a small stage, where starting the pool would cost more than it saves; the values are
        the same either way)."""
        if self.workers <= 1 or len(jobs) <= 1 or (inline and self.pool is None):
            for i, job in enumerate(jobs):
                yield i, fn(job)
            return
        if self.pool is None:
            self.pool = spawn_pool(self.workers)
        yield from self.pool.imap_unordered(_indexed, [(fn, i, j) for i, j in enumerate(jobs)])

    def close(self):
        if self.pool is not None:
            self.pool.terminate()
            self.pool.join()
            self.pool = None


def _indexed(arg):
    fn, i, job = arg
    return i, fn(job)
