"""Campaign runs end to end: failures recorded, determinism, executors agree, kill and resume."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import time
from pathlib import Path

import pytest

from verify.campaign.parsing import load_campaign
from verify.runs.runner import RunnerOptions, run_campaign
from verify.store import CampaignStore, StoreError

from verify_fixtures import (PYTHON, REPO, TINY_CAMPAIGN, VALID_CAMPAIGN, comparable, run_cli, store_rows,
                             write_campaign)


def _run(tmp_path: Path, text: str, out: str, **kw):
    campaign = load_campaign(write_campaign(tmp_path, text, f"{out}.toml"))
    options = RunnerOptions(output_dir=tmp_path / out, progress=False, command_line="pytest", **kw)
    return run_campaign(campaign, options, echo=lambda s: None)


@pytest.fixture(scope="module")
def tiny_done(tmp_path_factory):
    """The tiny campaign (two runs with an invalid scenario) run once on the local pool."""
    tmp = tmp_path_factory.mktemp("tiny")
    outcome = _run(tmp, TINY_CAMPAIGN, "out", workers=2)
    return tmp / "out", outcome


def test_a_raising_run_is_recorded_and_the_rest_complete(tiny_done):
    out, outcome = tiny_done
    rows = store_rows(out)
    assert len(rows) == 4
    failed = [r for r in rows if r["status"] == "failed"]
    done = [r for r in rows if r["status"] == "done"]
    assert {r["point"]["r_W"] for r in failed} == {500} and {r["point"]["r_W"] for r in done} == {15}
    for r in failed:
        assert r["failed_step"] == "scenario"
        assert "\n" not in r["error"]
        assert r["error"].startswith("scenario: r_W: warden error radius 500 m must be smaller than")
        assert r["traceback"] and "ScenarioError" in r["traceback"]  # kept for debugging, not shown as the error
    for r in done:
        assert r["plan"]["format"] == "covert-relay-plan"
        assert r["overall"] == "PASS" and r["verdicts"]["planner:speed"] == "PASS"
        assert r["versions"]["numpy"] and r["timings"]["solve_s"] > 0 and r["seed"] == 7
        assert r["attempts"] == 1
    assert outcome.counts == {"pending": 0, "running": 0, "done": 2, "failed": 2}
    report = json.loads((out / "report.json").read_text())
    assert {f["error"] for f in report["failures"]} == {r["error"] for r in failed}


def test_same_campaign_same_seeds_gives_identical_results(tmp_path):
    _run(tmp_path, VALID_CAMPAIGN, "first", workers=2)
    _run(tmp_path, VALID_CAMPAIGN, "second", workers=1)
    first, second = store_rows(tmp_path / "first"), store_rows(tmp_path / "second")
    assert len(first) == 4 and all(r["status"] == "done" for r in first)
    assert [comparable(r) for r in first] == [comparable(r) for r in second]
    # the comparison can fail: a different seed list gives other run ids
    third = load_campaign(write_campaign(tmp_path, VALID_CAMPAIGN.replace("seeds = [3]", "seeds = [4]"), "t.toml"))
    assert {s.run_id for s in third.runs()}.isdisjoint({r["run_id"] for r in first})


@pytest.mark.timeout(180)
def test_dask_executor_gives_the_same_results_as_the_local_pool(tmp_path):
    _run(tmp_path, VALID_CAMPAIGN, "local", workers=2)
    outcome = _run(tmp_path, VALID_CAMPAIGN, "dask", executor="dask", workers=2)
    local, dask = store_rows(tmp_path / "local"), store_rows(tmp_path / "dask")
    assert outcome.counts["done"] == 4
    assert [comparable(r) for r in local] == [comparable(r) for r in dask]
    with CampaignStore.open_dir(tmp_path / "dask", must_exist=True) as store:
        assert [s["executor"] for s in store.sessions()] == ["dask"]
    # the runs really executed in Dask worker processes, not in this one
    assert {r["worker"]["pid"] for r in dask}.isdisjoint({os.getpid()})


def test_store_refuses_reuse_without_resume_and_a_changed_campaign(tiny_done, tmp_path):
    out, _ = tiny_done
    res = run_cli("campaign", str(write_campaign(tmp_path, TINY_CAMPAIGN)), "-o", str(out), "--no-progress")
    assert res.returncode == 2 and "already holds a campaign store; pass --resume" in res.stderr
    changed = write_campaign(tmp_path, TINY_CAMPAIGN.replace("seeds = [7]", "seeds = [8]"), "changed.toml")
    res = run_cli("campaign", str(changed), "-o", str(out), "--resume", "--no-progress")
    assert res.returncode == 2 and "different settings" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    res = run_cli("report", str(tmp_path / "nothing-here"))
    assert res.returncode == 2 and "no campaign store" in res.stderr


def _wait(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _statuses(db: Path) -> dict[str, str]:
    if not db.exists():
        return {}
    conn = sqlite3.connect(db, timeout=5)
    try:
        return dict(conn.execute("SELECT run_id, status FROM runs"))
    except sqlite3.OperationalError:  # tables not created yet
        return {}
    finally:
        conn.close()


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie of a process we did not reap still answers signal 0
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except OSError:
        return False


@pytest.mark.timeout(180)
def test_killed_campaign_resumes_with_every_run_exactly_once(tmp_path):
    text = """
name = "killme"
schemes = ["prop"]
seeds = [1]
[scenario]
N1 = 8
N2 = 8
[sweep.grid]
T = [60, 70, 80, 90, 100, 110, 120, 130]
"""
    path = write_campaign(tmp_path, text)
    out = tmp_path / "out"
    db = out / "campaign.sqlite"
    expected = {s.run_id for s in load_campaign(path).runs()}
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(REPO)
    proc = subprocess.Popen([PYTHON, "-m", "verify", "campaign", str(path), "-o", str(out), "--workers", "1",
                             "--no-progress", "--no-report"], cwd=REPO, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        _wait(lambda: sum(s == "done" for s in _statuses(db).values()) >= 2, 90, "two finished runs")
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    before = {r["run_id"]: r for r in store_rows(out)}
    assert set(before) == expected
    finished_before = {k for k, r in before.items() if r["status"] == "done"}
    in_flight = {k for k, r in before.items() if r["status"] == "running"}
    assert 2 <= len(finished_before) < len(expected), "the kill should land mid-campaign"
    assert len(in_flight) <= 1  # one worker: at most one run was in flight
    # the pool's worker died with its parent (no orphan finishing runs in the background)
    worker_pids = {r["worker"]["pid"] for r in before.values() if r["worker"]}
    _wait(lambda: not any(_pid_alive(p) for p in worker_pids), 15, "the orphaned worker to exit")

    res = run_cli("campaign", "-o", str(out), "--resume", "--workers", "2", "--no-progress",  # stored campaign
                  timeout=150)
    assert res.returncode == 0, res.stderr
    assert "resuming" in res.stderr and "report:" in res.stdout
    after = {r["run_id"]: r for r in store_rows(out)}
    assert set(after) == expected  # every run exactly once: one row per run, no extras
    assert all(r["status"] == "done" for r in after.values())
    for run_id in finished_before:  # finished runs were not repeated or touched
        a, b = before[run_id], after[run_id]
        assert (a["attempts"], a["finished_at"], a["plan"], a["metrics"]) == \
               (b["attempts"], b["finished_at"], b["plan"], b["metrics"])
        assert b["attempts"] == 1
    repeated = {k for k, r in after.items() if r["attempts"] > 1}
    assert repeated <= in_flight  # only runs that were in flight ran twice
    assert all(r["attempts"] <= 2 for r in after.values())
    with CampaignStore.open_dir(out, must_exist=True) as store:
        sessions = store.sessions()
    assert [s["resumed"] for s in sessions] == [0, 1]
    assert sessions[0]["finished_at"] is None and sessions[1]["finished_at"]


def test_store_rejects_recording_a_finished_run_twice(tiny_done, tmp_path):
    out, _ = tiny_done
    copy = tmp_path / "copy"
    copy.mkdir()
    src = sqlite3.connect(out / "campaign.sqlite")
    dst = sqlite3.connect(copy / "campaign.sqlite")
    src.backup(dst)
    src.close()
    dst.close()
    with CampaignStore.open_dir(copy, must_exist=True) as store:
        done = next(store.rows(["done"]))
        with pytest.raises(StoreError, match="already done"):
            store.record_result({"run_id": done["run_id"], "status": "done"})
        with pytest.raises(StoreError, match="already done"):
            store.mark_running(done["run_id"])
        assert store.counts()["done"] == 2


@pytest.mark.timeout(120)
def test_ctrl_c_stops_the_pool_and_the_campaign_resumes(tmp_path):
    text = """
name = "interrupt"
schemes = ["prop"]
[scenario]
N1 = 8
N2 = 8
[sweep.grid]
T = [60, 80, 100, 120, 140, 160]
"""
    path = write_campaign(tmp_path, text)
    out = tmp_path / "out"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(REPO)
    # a suite started as a background job inherits SIGINT ignored (POSIX shells do that); the
    # campaign must see Ctrl-C as a terminal would deliver it
    proc = subprocess.Popen([PYTHON, "-m", "verify", "campaign", str(path), "-o", str(out), "--workers", "1",
                             "--no-progress"], cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        _wait(lambda: sum(s == "done" for s in _statuses(out / "campaign.sqlite").values()) >= 1, 90,
              "a finished run")
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == 130, stderr
    assert "interrupted; finished runs are stored" in stderr and "Traceback" not in stderr
    rows = store_rows(out)
    assert any(r["status"] == "done" for r in rows) and not all(r["status"] == "done" for r in rows)
    pids = {r["worker"]["pid"] for r in rows if r["worker"]}
    _wait(lambda: not any(_pid_alive(p) for p in pids), 15, "the pool's worker to stop")
    res = run_cli("campaign", "-o", str(out), "--resume", "--no-progress", timeout=100)
    assert res.returncode == 0, res.stderr
    assert all(r["status"] == "done" for r in store_rows(out))
