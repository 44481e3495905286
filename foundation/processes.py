"""The one policy for worker processes, shared by every pool of the project.

Prop's start portfolio (:mod:`planner.solvers.portfolio`), the Monte-Carlo executor
(:mod:`linksim.montecarlo.trial_workers`) and the campaign executors (:mod:`verify.runs.workers`) all
start their workers with :func:`worker_pool`; the workers of a Dask ``LocalCluster`` take the
same policy through this module as their preload (:func:`dask_worker_options`), and the flight
bridge starts its own mock autopilot with :func:`die_with_parent` as well:

- a worker dies with the process that started it: it asks the kernel for SIGKILL when its
  parent dies (``PR_SET_PDEATHSIG`` on Linux), so a parent stopped by SIGTERM or SIGKILL leaves
  no worker computing for no one;
- a worker ignores SIGINT: the parent owns Ctrl-C and stops the pool (:func:`stop_pool`), and
  takes SIGTERM with the default action;
- a local pool has at most as many workers as the cores this process may run on (at least 2
  allowed, :func:`too_many_workers`): more only slow a CPU-bound job down, and a typo such as
  10000 would fork thousands of processes.

It sits in the bottom layer (:mod:`foundation`), so that every package uses it without the
data flow turning back.
"""

from __future__ import annotations

import os
import signal
import sys
from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:  # the pool machinery loads with the first pool: a command that starts none skips it
    from concurrent.futures import ProcessPoolExecutor

#: ``prctl`` option asking for a signal when the parent dies (linux/prctl.h).
PR_SET_PDEATHSIG = 1


def available_cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def worker_limit() -> int:
    """The most local worker processes a pool may have: the usable cores, at least 2."""
    return max(2, available_cores())


def too_many_workers(value: int) -> str | None:
    """Why ``value`` local worker processes are too many for this machine, or None."""
    if value > worker_limit():
        return f"{value} is more than this machine's {available_cores()} core(s) (at most {worker_limit()})"
    return None


def die_with_parent(parent_pid: int | None = None, sig: int = signal.SIGKILL) -> None:
    """Have the kernel send ``sig`` to this process when the process that started it dies (Linux;
    elsewhere nothing). ``parent_pid``: exit at once if that parent is already gone (it died
    before the request took effect). Usable as a ``subprocess.Popen`` ``preexec_fn``; the request
    survives ``exec``."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(sig))
        except (OSError, AttributeError):
            pass
    if parent_pid is not None and os.getppid() != parent_pid:
        os._exit(1)


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Stop a pool now (an error or Ctrl-C/SIGTERM in the parent): cancel what is queued and
    terminate its workers (processes this pool started), killing those that do not stop."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        if proc.is_alive():
            proc.terminate()
    for proc in processes:
        proc.join(timeout=5)
        if proc.is_alive():
            proc.kill()
            proc.join(timeout=5)


def _enter_policy(parent_pid: int | None) -> None:
    """What every worker does first: die with ``parent_pid``, leave Ctrl-C to the parent (which
    stops the pool), show no numpy warnings."""
    from foundation.cli import quiet_numerics  # here: foundation.cli builds on this module

    die_with_parent(parent_pid)
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread (a Dask preload may run elsewhere): death still ends it
        pass
    quiet_numerics()


def _init_worker(parent_pid: int, initializer: Callable | None, initargs: tuple) -> None:
    _enter_policy(parent_pid)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a forked worker must not inherit the parent's handler
    if initializer is not None:
        initializer(*initargs)


#: Environment variable telling a Dask worker the PID of the process that started its cluster.
DASK_PARENT_ENV = "FOUNDATION_DASK_PARENT_PID"


def dask_worker_options(env: dict[str, str] | None = None) -> dict:
    """``LocalCluster`` keyword arguments that put its worker processes under this policy: this
    module as their preload (Dask then calls :func:`dask_setup` in each) and the PID of this
    process in their environment (with ``env`` added)."""
    return {"preload": [__name__], "env": {**(env or {}), DASK_PARENT_ENV: str(os.getpid())}}


def dask_setup(worker) -> None:
    """Dask's preload hook, run in every worker process of a cluster started with
    :func:`dask_worker_options`: the worker dies with the process that started the cluster (its
    nannies live in that process), ignores SIGINT and shows no numpy warnings."""
    parent = os.environ.get(DASK_PARENT_ENV)
    _enter_policy(int(parent) if parent else None)


def pool_context(start: str = "fork"):
    """The multiprocessing context for ``start`` ("fork": workers start in milliseconds with
    everything imported; used where the platform has it, else "spawn")."""
    import multiprocessing

    if start == "fork" and not ("fork" in multiprocessing.get_all_start_methods() and sys.platform == "linux"):
        start = "spawn"
    return multiprocessing.get_context(start)


def worker_pool(workers: int, start: str = "fork", initializer: Callable | None = None,
                initargs: tuple = ()) -> ProcessPoolExecutor:
    """A process pool of ``workers`` workers under the policy above (``initializer`` runs in each
    worker after it has asked to die with its parent). Raises ValueError (the reason, one line)
    for more workers than :func:`worker_limit`."""
    from concurrent.futures import ProcessPoolExecutor

    problem = too_many_workers(workers)
    if problem:
        raise ValueError(problem)
    return ProcessPoolExecutor(max_workers=workers, mp_context=pool_context(start), initializer=_init_worker,
                               initargs=(os.getpid(), initializer, initargs))
