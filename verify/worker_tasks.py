"""Task functions the executors run in worker processes (local pool or Dask workers).

They live in an importable module (not ``__main__``) so that both a spawned process pool and a
remote Dask worker can unpickle them by name.
"""

from __future__ import annotations

import os

#: Every worker runs one numerical task per core: no nested BLAS/OpenMP threading.
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def single_thread_environment() -> None:
    """Set the one-thread BLAS/OpenMP variables (inherited by processes started afterwards)."""
    for key, value in SINGLE_THREAD_ENV.items():
        os.environ[key] = value


def init_local_worker() -> None:
    """Initializer of the local process pool's workers (which die with their parent and leave
    Ctrl-C to it: :func:`foundation.processes.worker_pool`)."""
    single_thread_environment()


def execute_run(spec: dict) -> dict:
    """Run one campaign point (``verify.point_run.run_point``) and return its record."""
    from verify.point_run import run_point

    return run_point(spec)
