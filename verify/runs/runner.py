"""Running a campaign: enumerate its runs, execute them, store each one as it finishes.

The parent process owns the store. It keeps at most ``executor.slots`` runs in flight (marked
``running`` in the store before they are submitted) so that a kill repeats at most those on
resume; every finished run is committed in its own transaction before the next is awaited.
"""

from __future__ import annotations

import shlex
import sys
from concurrent.futures.process import BrokenProcessPool
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from tqdm import tqdm

from foundation.io import write_text_atomic
from planner.plan import seal_plan_document, sign_key_id
from verify.campaign.model import Campaign
from verify.provenance import git_commit, machine, package_versions
from verify.runs.steps import check_step_settings
from verify.runs.workers import Executor, ExecutorError, LocalExecutor, execute_run, make_executor
from verify.store import (LOCK_NAME, MARKER_NAME, CampaignStore, DirectoryLock, StoreError,
                          campaign_directory, check_campaign_directory)

#: Seconds between checks for finished runs (also how quickly Ctrl-C is noticed).
POLL_S = 0.5


@dataclass(frozen=True)
class RunnerOptions:
    """How a campaign is executed (the ``campaign`` command's options)."""

    output_dir: Path
    executor: str = "local"
    workers: int | None = None
    scheduler: str | None = None
    resume: bool = False
    retry_failed: bool = False
    progress: bool = True
    report: bool = True
    command_line: str = field(default_factory=lambda: shlex.join([Path(sys.executable).name, *sys.argv]))
    #: HMAC key the parent signs every stored plan with (``--sign-key``); never sent to workers
    sign_key: bytes | None = field(default=None, repr=False)


@dataclass(frozen=True)
class CampaignOutcome:
    """The store's status counts, the runs run now, the report's paths (None: not written)."""

    counts: dict
    ran: int
    report: dict | None


def _worker_failure(spec: dict, err: BaseException) -> dict:
    """The record of a run whose worker died or whose task could not be executed."""
    if isinstance(err, BrokenProcessPool):
        text = ("the local worker pool broke while this run was in flight (a worker process was killed "
                "or crashed); rerun it with --resume --retry-failed")
    else:
        text = f"{type(err).__name__}: {' '.join(str(err).split())}"
    return {"run_id": spec["run_id"], "index": spec["index"], "point": spec["point"], "scheme": spec["scheme"],
            "seed": spec["seed"], "scenario": spec["scenario"], "status": "failed", "failed_step": "worker",
            "error": f"worker: {text}", "traceback": None, "plan": None, "plan_hash": None, "metrics": None,
            "planner_checks": None, "montecarlo": None, "flight": None, "verdicts": {}, "overall": None,
            "timings": {}, "warnings": []}


def session_provenance(campaign: Campaign, options: RunnerOptions) -> dict:
    return {"command_line": options.command_line, "campaign_source": campaign.source,
            "campaign_hash": campaign.campaign_hash, "seeds": list(campaign.seeds),
            "versions": package_versions(), "git": git_commit(), "machine": machine(),
            "executor": options.executor, "workers": options.workers, "scheduler": options.scheduler,
            "plan_sign_key_id": sign_key_id(options.sign_key) if options.sign_key else None}


def open_campaign_store(campaign: Campaign, options: RunnerOptions) -> tuple[CampaignStore, bool]:
    """Open the output directory's store and check it may be used; returns (store, resumed).

    A new store is not initialized here (see :func:`run_campaign`): if the executor then fails to
    start, the directory holds no campaign and the same command can simply be run again.
    """
    out = Path(options.output_dir)
    store = CampaignStore.open_dir(out)
    try:
        if "campaign_hash" in store.meta():
            if not options.resume:
                raise StoreError(f"{out}: already holds a campaign store; pass --resume to continue it "
                                 f"or choose another output directory with -o")
            store.check_resumable(campaign)
            return store, True
        return store, False
    except BaseException:
        store.close()
        raise


def run_campaign(campaign: Campaign, options: RunnerOptions,
                 echo: Callable[[str], None] = print) -> CampaignOutcome:
    """Run (or resume) a campaign into ``options.output_dir`` and write its report.

    The directory is locked for the whole run (a second writer is refused, naming the holder's
    PID). If nothing could be stored (the executor did not start), a directory this call
    created is removed again. The check and flight settings are checked before anything else
    (:func:`verify.runs.steps.check_step_settings`).
    """
    check_step_settings(campaign)
    out = Path(options.output_dir)
    created = not out.exists()
    check_campaign_directory(out)
    try:
        with DirectoryLock(campaign_directory(out)):
            return _run_locked(campaign, options, echo)
    finally:
        if created and out.is_dir() and {p.name for p in out.iterdir()} <= {LOCK_NAME}:
            (out / LOCK_NAME).unlink(missing_ok=True)
            out.rmdir()


def _run_locked(campaign: Campaign, options: RunnerOptions, echo: Callable[[str], None]) -> CampaignOutcome:
    store, resumed = open_campaign_store(campaign, options)
    with store:
        runs = campaign.runs()
        todo = (store.pending_specs(retry_failed=options.retry_failed) if resumed
                else [spec.as_dict() for spec in runs])
        ran = 0
        try:
            executor = make_executor(options.executor, options.workers, options.scheduler) if todo else None
        except ExecutorError:
            if not resumed:
                store.remove()  # a failed start leaves no empty store behind
            raise
        echo(f"campaign '{campaign.name}': {len(runs)} run(s) -> {options.output_dir}")
        if resumed:
            c = store.counts()
            echo(f"resuming {options.output_dir}: {c['done']} done, {c['failed']} failed, {len(todo)} to run")
        with executor if executor is not None else nullcontext():  # Ctrl-C aborts it, else it closes
            if not resumed:
                store.initialize(campaign, runs)
                write_text_atomic(Path(options.output_dir) / MARKER_NAME,
                                  "a covert-relay campaign directory (verify campaign)\n")
                write_text_atomic(Path(options.output_dir) / "campaign.toml", campaign.text)
            session = store.start_session(options.command_line, options.executor, options.workers, resumed,
                                          session_provenance(campaign, options))
            if executor is not None:
                ran = _execute(store, executor, todo, len(runs), campaign.name, options)
            store.finish_session(session)
        counts = store.counts()
    report = None
    if options.report:
        from verify.report import write_report

        report = write_report(options.output_dir)
    return CampaignOutcome(counts, ran, report)


def execute_specs(specs: list[dict], executor: Executor, on_result: Callable[[dict], None],
                  on_submit: Callable[[dict], None] | None = None, bar: tqdm | None = None,
                  failed_before: int = 0) -> int:
    """Run ``specs`` on ``executor``, keeping at most ``executor.slots`` in flight; returns how many finished.

    ``on_submit(spec)`` runs before a spec is submitted and ``on_result(record)`` as each one
    finishes (in the calling process, in completion order). A task whose worker died yields a
    failed record instead of an exception.
    """
    queue = list(specs)
    in_flight: dict = {}
    finished, failed = 0, failed_before

    def finish(record: dict) -> None:
        nonlocal finished, failed
        on_result(record)
        finished += 1
        failed += record["status"] == "failed"
        if bar is not None:
            bar.update(1)
            bar.set_postfix(failed=failed)

    while queue or in_flight:
        while queue and len(in_flight) < executor.slots:
            spec = queue.pop(0)
            if on_submit is not None:
                on_submit(spec)
            future = executor.submit(execute_run, spec, key=f"run-{spec['run_id'][:16]}-{spec['index']}")
            in_flight[future] = spec
        done, _ = executor.wait_any(in_flight, timeout=POLL_S)
        broken = False
        for future in done:
            spec = in_flight.pop(future)
            try:
                record = future.result()
            except BrokenProcessPool as err:
                record, broken = _worker_failure(spec, err), True
            except Exception as err:  # e.g. a Dask worker lost mid-task
                record = _worker_failure(spec, err)
            finish(record)
        if broken and isinstance(executor, LocalExecutor):
            # every run in a broken pool is lost: record them, start a fresh pool for the rest
            for future, spec in list(in_flight.items()):
                in_flight.pop(future)
                finish(_worker_failure(spec, BrokenProcessPool()))
            executor.restart()
    return finished


def _signed(record: dict, sign_key: bytes | None) -> dict:
    """``record`` with its plan signed (in the parent: the key never leaves this process)."""
    if sign_key is None or record.get("plan") is None:
        return record
    return {**record, "plan": seal_plan_document(record["plan"], sign_key)}


def _execute(store: CampaignStore, executor: Executor, todo: list[dict], total: int, name: str,
             options: RunnerOptions) -> int:
    failed = store.counts()["failed"] if not options.retry_failed else 0
    with tqdm(total=total, initial=total - len(todo), unit="run", desc=name, disable=not options.progress,
              dynamic_ncols=True, file=sys.stderr) as bar:
        bar.set_postfix(failed=failed)
        return execute_specs(todo, executor, on_result=lambda record: store.record_result(
                                 _signed(record, options.sign_key)),
                             on_submit=lambda spec: store.mark_running(spec["run_id"]), bar=bar,
                             failed_before=failed)
