"""Stress harness: the end-to-end MAVLink and flight tests run N times while CPU hogs keep every
core busy; pass counts per test.

    python -m benchmarks.flaky                    # 20 runs, writes benchmarks/results/flaky.{json,md}
    python -m benchmarks.flaky --runs 3 --workers 2 tests/test_mavlink_faults.py

Each run is one ``python -m pytest`` process over the selection (default: :data:`DEFAULT_TESTS`
minus the tests that start no vehicle, :data:`DEFAULT_DESELECT`), its outcomes read from a JUnit
XML report. ``--hogs`` busy-loop processes (default: one per core) run for the whole session, and
``--workers`` pytest runs go side by side (a CI machine shared by several jobs). The machine's
own load is part of the measurement: the results record the load average and the CPU busy
fraction sampled during the runs, besides the hogs started here.

The hogs are stopped by PID when the harness ends, and each one also ends by itself after
``--max-hog-s`` seconds, so none outlives an interrupted harness for long.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import xml.etree.ElementTree as ET
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from benchmarks.common import RESULTS, ROOT, machine, machine_sentence

#: The end-to-end tests: a mock autopilot (in-process or a subprocess) and a real client.
DEFAULT_TESTS = ("tests/test_mavlink_faults.py", "tests/test_mavlink_mavsdk.py", "tests/test_flight_fly.py",
                 "tests/test_verify_flight.py")
#: Tests of those files that start no vehicle (argument and file checks): not timing-dependent.
DEFAULT_DESELECT = "not bad_input and not qgc_export_import and not settings_are_validated"


def _hog(stop_at: float) -> None:
    """Burn one core until ``stop_at`` (wall clock)."""
    x = 0
    while time.time() < stop_at:
        for _ in range(100_000):
            x = (x * 1103515245 + 12345) & 0xFFFFFFFF


def _cpu_times() -> tuple[float, float]:
    """(busy, total) jiffies of all CPUs from /proc/stat."""
    with open("/proc/stat") as fh:
        fields = [float(v) for v in fh.readline().split()[1:]]
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0.0)  # idle + iowait
    total = sum(fields[:8])
    return total - idle, total


class LoadSampler:
    """Samples the 1-min load average and the CPU busy fraction every ``period`` s."""

    def __init__(self, period: float = 5.0):
        self.period = period
        self.loadavg: list[float] = []
        self.busy: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        prev = _cpu_times()
        while not self._stop.wait(self.period):
            cur = _cpu_times()
            dt = cur[1] - prev[1]
            if dt > 0:
                self.busy.append((cur[0] - prev[0]) / dt)
            prev = cur
            self.loadavg.append(os.getloadavg()[0])

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(self.period + 1)

    def summary(self) -> dict:
        def stats(xs):
            return {"min": round(min(xs), 2), "mean": round(sum(xs) / len(xs), 2), "max": round(max(xs), 2)} \
                if xs else None
        return {"samples": len(self.loadavg), "loadavg_1min": stats(self.loadavg),
                "cpu_busy_fraction": stats(self.busy)}


def read_junit(path: Path) -> list[dict]:
    """One row per test case of a pytest JUnit XML report: id, outcome, seconds, message."""
    rows = []
    for case in ET.parse(path).getroot().iter("testcase"):
        module = case.get("classname", "").replace(".", "/")
        test_id = f"{module}.py::{case.get('name')}"
        outcome, message = "passed", ""
        for kind in ("failure", "error", "skipped"):
            node = case.find(kind)
            if node is not None:
                outcome = {"failure": "failed", "error": "error", "skipped": "skipped"}[kind]
                message = (node.get("message") or node.text or "").strip().splitlines()[:1]
                message = message[0][:600] if message else ""
                break
        rows.append({"id": test_id, "outcome": outcome, "seconds": float(case.get("time", 0.0)),
                     "message": message})
    return rows


#: Running pytest processes (each the leader of its own process group) and a flag to start no more.
_RUNNING: set = set()
_STOPPING = threading.Event()


def _interrupt(signum, frame):
    """SIGTERM (e.g. from ``timeout``) unwinds like Ctrl-C, so hogs and runs are stopped."""
    raise KeyboardInterrupt


def _stop_runs() -> None:
    """Stop every running pytest process group (its vehicles and flights with it)."""
    _STOPPING.set()
    for proc in list(_RUNNING):
        try:
            os.killpg(proc.pid, signal.SIGTERM)
        except OSError:
            pass


def run_once(index: int, tests: list[str], deselect: str, workdir: Path, timeout_s: float) -> dict:
    """One pytest process over ``tests``; its per-test outcomes and wall time."""
    report = workdir / f"run{index:03d}.xml"
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--junitxml={report}",
           "-o", "junit_family=xunit1", *tests]
    if deselect:
        cmd += ["-k", deselect]
    t0 = time.monotonic()
    if _STOPPING.is_set():
        return {"run": index, "returncode": None, "wall_s": 0.0, "summary": "not started", "tests": []}
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    _RUNNING.add(proc)
    try:
        out, _ = proc.communicate(timeout=timeout_s)
        code = proc.returncode
        tail = out.strip().splitlines()[-1:] if out else []
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.communicate()
        code, tail = None, [f"pytest run exceeded {timeout_s:g} s"]
    finally:
        _RUNNING.discard(proc)
    wall = time.monotonic() - t0
    rows = read_junit(report) if report.exists() else []
    return {"run": index, "returncode": code, "wall_s": round(wall, 1), "summary": tail[0] if tail else "",
            "tests": rows}


def _print_run(run: dict) -> None:
    bad = [r for r in run["tests"] if r["outcome"] in ("failed", "error")]
    print(f"run {run['run']}: {len(run['tests'])} tests, {len(bad)} failed, {run['wall_s']} s "
          f"({run['summary']})", flush=True)
    for r in bad:
        print(f"  {r['id']}: {r['message']}", flush=True)


def aggregate(runs: list[dict]) -> dict:
    """Per test: runs, passed, failed (failures + errors), skipped, max seconds, failure messages."""
    out: dict[str, dict] = {}
    for run in runs:
        for row in run["tests"]:
            t = out.setdefault(row["id"], {"runs": 0, "passed": 0, "failed": 0, "skipped": 0,
                                           "max_s": 0.0, "failures": []})
            t["runs"] += 1
            t["max_s"] = round(max(t["max_s"], row["seconds"]), 2)
            if row["outcome"] == "passed":
                t["passed"] += 1
            elif row["outcome"] == "skipped":
                t["skipped"] += 1
            else:
                t["failed"] += 1
                if len(t["failures"]) < 3:
                    t["failures"].append(f"run {run['run']}: {row['message']}")
    return dict(sorted(out.items()))


def write_markdown(doc: dict, path: Path) -> None:
    load = doc["load"]
    lines = ["# Stress harness: end-to-end MAVLink/flight tests on a busy machine", "",
             *([doc["note"], ""] if doc.get("note") else []),
             f"{machine_sentence(doc['machine'])}; "
             f"{doc['hogs']} CPU hog process(es) started here for the whole session, "
             f"{doc['workers']} pytest run(s) side by side; {doc['runs']} runs; commit {doc['commit']}.", "",
             f"Load while measuring (sampled every {doc['load_period_s']:g} s, {load['samples']} samples): "
             f"1-min load average {_fmt(load['loadavg_1min'])}; CPU busy fraction "
             f"{_fmt(load['cpu_busy_fraction'])} (the hogs, the pytest runs with their vehicles and "
             f"flights, and whatever else the machine's other users ran meanwhile). Wall time "
             f"{doc['wall_s']:.0f} s; per run {_fmt(doc['run_wall_s'])} s.", "",
             "| test | runs | passed | failed | skipped | slowest (s) |", "|---|---|---|---|---|---|"]
    for test_id, t in doc["tests"].items():
        lines.append(f"| `{test_id}` | {t['runs']} | {t['passed']} | {t['failed']} | {t['skipped']} | {t['max_s']} |")
    lines += ["", f"Total: {doc['total']['passed']} passed, {doc['total']['failed']} failed, "
              f"{doc['total']['skipped']} skipped of {doc['total']['runs']} test runs."]
    failures = [(tid, msg) for tid, t in doc["tests"].items() for msg in t["failures"]]
    if failures:
        lines += ["", "## Failures (first three per test)", ""]
        lines += [f"- `{tid}` {msg}" for tid, msg in failures]
    path.write_text("\n".join(lines) + "\n")


def _fmt(stats) -> str:
    if not stats:
        return "n/a"
    return f"min {stats['min']} / mean {stats['mean']} / max {stats['max']}"


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                              text=True, timeout=10).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tests", nargs="*", help=f"pytest paths or node ids (default: {' '.join(DEFAULT_TESTS)})")
    ap.add_argument("--runs", type=int, default=20, help="pytest runs in all (default 20)")
    ap.add_argument("--workers", type=int, default=1, help="pytest runs side by side (default 1)")
    ap.add_argument("--hogs", type=int, default=os.cpu_count() or 2, help="CPU hog processes (default: one per core)")
    ap.add_argument("-k", dest="deselect", default=None,
                    help=f"pytest -k expression (default with the default tests: {DEFAULT_DESELECT!r})")
    ap.add_argument("--run-timeout-s", type=float, default=1800.0, help="bound on one pytest run")
    ap.add_argument("--max-hog-s", type=float, default=4 * 3600.0, help="a hog ends by itself after this")
    ap.add_argument("--load-period-s", type=float, default=5.0)
    ap.add_argument("--commit", default=None, help="commit the tree is at (default: git rev-parse HEAD)")
    ap.add_argument("-o", "--output", default=str(RESULTS / "flaky"), help="output stem (.json and .md)")
    args = ap.parse_args(argv)
    for name in ("runs", "workers"):
        if getattr(args, name) < 1:
            ap.error(f"--{name} must be at least 1")
    if args.hogs < 0:
        ap.error("--hogs must be at least 0")
    tests = args.tests or list(DEFAULT_TESTS)
    deselect = args.deselect if args.deselect is not None else ("" if args.tests else DEFAULT_DESELECT)

    signal.signal(signal.SIGTERM, _interrupt)
    ctx = multiprocessing.get_context("spawn")
    hogs = [ctx.Process(target=_hog, args=(time.time() + args.max_hog_s,), daemon=True) for _ in range(args.hogs)]
    t0 = time.monotonic()
    runs: list[dict] = []
    try:
        for h in hogs:
            h.start()
        with LoadSampler(args.load_period_s) as sampler, tempfile.TemporaryDirectory() as tmp, \
                ThreadPoolExecutor(max_workers=args.workers) as pool:
            futures = [pool.submit(run_once, k + 1, tests, deselect, Path(tmp), args.run_timeout_s)
                       for k in range(args.runs)]
            try:
                for fut in futures:
                    runs.append(fut.result())
                    _print_run(runs[-1])
            except KeyboardInterrupt:
                _stop_runs()  # before the pool waits for its threads
                raise
    finally:
        for h in hogs:
            if h.pid is not None and h.is_alive():
                os.kill(h.pid, 15)
        for h in hogs:
            h.join(5)
    wall = time.monotonic() - t0
    per_test = aggregate(runs)
    run_walls = [r["wall_s"] for r in runs]
    doc = {
        "benchmark": "flaky", "commit": args.commit or _commit(), "runs": args.runs, "workers": args.workers, "hogs": args.hogs,
        "tests_selected": tests, "k": deselect,
        "machine": machine(),
        "load_period_s": args.load_period_s, "load": sampler.summary(), "wall_s": round(wall, 1),
        "run_wall_s": {"min": min(run_walls), "mean": round(sum(run_walls) / len(run_walls), 1), "max": max(run_walls)},
        "runs_detail": [{k: v for k, v in r.items() if k != "tests"} for r in runs],
        "tests": per_test,
        "total": {k: sum(t[k] for t in per_test.values()) for k in ("runs", "passed", "failed", "skipped")},
    }
    stem = Path(args.output)
    stem.parent.mkdir(parents=True, exist_ok=True)
    stem.with_suffix(".json").write_text(json.dumps(doc, indent=1) + "\n")
    write_markdown(doc, stem.with_suffix(".md"))
    print(f"{doc['total']['failed']} failures in {doc['total']['runs']} test runs; "
          f"wrote {stem.with_suffix('.json')} and {stem.with_suffix('.md')}")
    return 1 if doc["total"]["failed"] else 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        print("flaky: interrupted; hogs and runs stopped, no results written", file=sys.stderr)
        sys.exit(130)
