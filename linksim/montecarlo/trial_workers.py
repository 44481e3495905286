"""Run jobs block by block, in this process or in worker processes.

Each task is one seeding block of one job; tallies are merged as tasks finish (merging is
order-free), so the result is the same for any number of workers.
"""

from __future__ import annotations

import contextlib
import os
import sys
import types

from linksim.montecarlo.streams import STREAM_BLOCK, Tally, block_ranges

#: Fewer samples than this run in this process whatever the worker count: about a tenth of a
#: second on one core, less than loading the pool machinery and forking workers costs.
PARALLEL_MIN_SAMPLES = 1 << 22


def run_jobs(jobs, seed: int, chunk: int, workers: int = 1, progress: bool = False,
                  first_trials=None) -> list[Tally]:
    """Simulate every job; returns one merged :class:`Tally` per job, in order.

    ``first_trials[i]`` (a multiple of STREAM_BLOCK) skips the blocks of job i that an
    earlier call already simulated: the blocks are the same whatever the total, so a longer run
    extends a shorter one (the sequential test relies on this).
    """
    first_trials = first_trials or [0] * len(jobs)
    for c, first in zip(jobs, first_trials):
        if first % STREAM_BLOCK and first < c.trials:
            raise ValueError(f"{c.name}: can only continue from a whole seeding block, not trial {first}")
    tasks = [(i, b, start, count)
             for i, c in enumerate(jobs)
             for b, (start, count) in enumerate(block_ranges(c.trials))
             if start >= first_trials[i]]
    # interleave jobs so the progress bar moves evenly
    tasks.sort(key=lambda t: (t[1], t[0]))
    tallies = [Tally(c.rows) for c in jobs]
    samples = sum(t[3] * jobs[t[0]].slots for t in tasks)
    with _progress_bar(samples, progress and sys.stderr.isatty()) as bar:
        if workers <= 1 or len(tasks) <= 1 or samples < PARALLEL_MIN_SAMPLES:
            for i, b, start, count in tasks:
                tallies[i].merge(jobs[i].run_block(seed, b, start, count, chunk))
                bar.update(count * jobs[i].slots)
        else:
            _run_parallel(jobs, tasks, tallies, seed, chunk, workers, bar)
    return tallies


def _run_parallel(jobs, tasks, tallies, seed, chunk, workers, bar):
    from concurrent.futures import FIRST_COMPLETED, wait

    from foundation.processes import stop_pool, worker_pool

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    pending = list(reversed(tasks))
    # workers die with this process and ignore Ctrl-C (foundation.processes)
    with worker_pool(workers, "fork") as pool:
        running = {}
        try:
            while pending or running:
                # keep a bounded queue: memory stays flat however many blocks there are
                while pending and len(running) < 2 * workers:
                    i, b, start, count = pending.pop()
                    fut = pool.submit(jobs[i].run_block, seed, b, start, count, chunk)
                    running[fut] = (i, count)
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in done:
                    i, count = running.pop(fut)
                    tallies[i].merge(fut.result())
                    bar.update(count * jobs[i].slots)
        except BaseException:
            stop_pool(pool)
            raise


#: What a hidden progress bar does with an update: nothing.
_HIDDEN_BAR = types.SimpleNamespace(update=lambda n: None)


def _progress_bar(total: int, shown: bool):
    """tqdm's bar over ``total`` samples on a terminal; else one that ignores updates, without
    importing tqdm (a small check's start-up)."""
    if not shown:
        return contextlib.nullcontext(_HIDDEN_BAR)
    from tqdm import tqdm

    return tqdm(total=total, unit="sample", unit_scale=True, file=sys.stderr, dynamic_ncols=True,
                desc="simulating", leave=False)
