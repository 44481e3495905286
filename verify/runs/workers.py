"""Where campaign runs execute -- a local process pool or a Dask cluster -- and the task they run.

Both executors expose the same small interface (:class:`Executor`), so the runner has one code
path: it keeps at most :attr:`Executor.slots` runs in flight, waits for any to finish and
stores it. The task, :func:`execute_run`, lives in this importable module (not ``__main__``) so
that both a spawned process pool and a remote Dask worker can unpickle it by name.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import os

from foundation.processes import available_cores, dask_worker_options, stop_pool, worker_pool

EXECUTORS = ("local", "dask")


#: Every worker runs one numerical task per core: no nested BLAS/OpenMP threading.
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def single_thread_environment() -> None:
    """Set the one-thread BLAS/OpenMP variables (inherited by processes started afterwards)."""
    os.environ.update(SINGLE_THREAD_ENV)


def execute_run(spec: dict) -> dict:
    """Run one campaign point (:func:`verify.runs.point.run_point`) and return its record."""
    from verify.runs.point import run_point

    return run_point(spec)


class ExecutorError(RuntimeError):
    """An executor could not be started or reached; ``str(err)`` is one line."""


class Executor:
    """Runs tasks on ``slots`` workers: ``submit(fn, arg, key)`` returns a future,
    ``wait_any(futures, timeout)`` the (done, not done) sets, ``close()`` ends it and ``abort()``
    stops it now (Ctrl-C: what is queued is cancelled, what runs is stopped)."""

    slots: int

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None and issubclass(exc_type, KeyboardInterrupt):
            self.abort()
        else:
            self.close()


class LocalExecutor(Executor):
    """A ``concurrent.futures`` process pool on this machine (spawned, single-threaded workers
    that die with their parent and leave Ctrl-C to it: :func:`foundation.processes.worker_pool`)."""

    def __init__(self, workers: int | None = None):
        self.slots = workers or available_cores()  # the runs are single-threaded
        single_thread_environment()
        self._start()

    def _start(self) -> None:
        try:
            self.pool = worker_pool(self.slots, "spawn", initializer=single_thread_environment)
        except ValueError as err:
            raise ExecutorError(f"--workers: {err}") from None

    def restart(self) -> None:
        """Replace a broken pool (a worker died) with a fresh one."""
        self.pool.shutdown(wait=False, cancel_futures=True)
        self._start()

    def submit(self, fn, arg, key):
        return self.pool.submit(fn, arg)

    def wait_any(self, futures, timeout=None):
        return cf.wait(list(futures), timeout=timeout, return_when=cf.FIRST_COMPLETED)

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)

    def abort(self) -> None:
        # the runs in flight stay 'running' in the store and --resume redoes them
        stop_pool(self.pool)


class DaskExecutor(Executor):
    """A Dask distributed client: a given scheduler, or a loopback ``LocalCluster``."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None):
        single_thread_environment()
        from distributed import Client, LocalCluster

        self.cluster = None
        try:
            if scheduler:
                self.client = Client(scheduler, timeout="10s")
            else:
                n = workers or available_cores()  # the runs are single-threaded
                self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                            host="127.0.0.1", dashboard_address=None,
                                            silence_logs=logging.CRITICAL,  # our error path speaks
                                            **dask_worker_options(SINGLE_THREAD_ENV))
                self.client = Client(self.cluster)
        except Exception as err:  # OSError, TimeoutError, ValueError for a malformed address
            if self.cluster is not None:
                self.cluster.close()
            where = f"the scheduler at {scheduler}" if scheduler else "a LocalCluster"
            text = " ".join(str(err).split()) or type(err).__name__
            raise ExecutorError(f"--executor dask: cannot reach {where} ({text})") from None
        threads = sum(self.client.nthreads().values())
        if threads < 1:
            self.close()
            raise ExecutorError(f"--scheduler {scheduler}: the cluster has no workers")
        self.slots = workers if (scheduler and workers) else threads

    def submit(self, fn, arg, key):
        return self.client.submit(fn, arg, key=key, pure=False)

    def wait_any(self, futures, timeout=None):
        from distributed import wait

        futures = list(futures)
        try:
            return wait(futures, timeout=timeout, return_when="FIRST_COMPLETED")
        except TimeoutError:
            return set(), set(futures)

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def abort(self) -> None:
        self.client.cancel(list(self.client.futures.values()) if hasattr(self.client, "futures") else [])
        self.close()


def make_executor(kind: str, workers: int | None = None, scheduler: str | None = None) -> Executor:
    if kind == "local":
        if scheduler:
            raise ExecutorError("--scheduler needs --executor dask")
        return LocalExecutor(workers)
    if kind == "dask":
        return DaskExecutor(workers, scheduler)
    raise ExecutorError(f"--executor: unknown executor {kind!r} (known: {', '.join(EXECUTORS)})")
