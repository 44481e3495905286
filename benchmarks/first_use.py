"""Benchmark of the first-use commands on the flight-ready default plan (``planner solve
--flight-ready``): ``linksim check`` and ``linksim fly``.

Measures, each command in a fresh process exactly as a user types it:
- ``python -m linksim check plan.json --warden paper --trials 1000000`` on one and two workers:
  warden trial-slots (:func:`benchmarks.common.warden_trial_slots`, the unit of
  :mod:`benchmarks.montecarlo` as well) per second per core over the whole command, by wall time
  (trial-slots / wall / workers) and by CPU time of the command and its workers (what a core does
  whatever else the machine runs); target >= 12 M per core; the document's samples (every
  simulation job) are listed beside;
- ``python -m linksim fly plan.json -o flight.json`` on the built-in mock at its default
  speed-up, and at half and 1.5 times it for comparison: verdict and wall time; target PASS in
  <= 30 s wall.

Usage, from the repository root: ``python -m benchmarks.first_use [--flights K] [-o benchmarks/results]``.
Writes ``first_use.json`` and ``first_use.md`` in the output directory.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import RESULTS, ROOT, machine, machine_sentence, warden_trial_slots, write_result

CHECK_TARGET_PER_CORE = 12e6
FLY_TARGET_S = 30.0


def _timed(cmd: list[str], cwd: Path) -> dict:
    """Run ``cmd``; its exit code, wall time, CPU seconds (it and its children) and load average."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=600)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"exit_code": proc.returncode, "wall_s": wall, "cpu_s": cpu, "load": os.getloadavg()[0],
            "stderr": proc.stderr.strip().splitlines()[-1:] if proc.returncode not in (0, 1) else []}


def check_runs(plan: Path, work: Path) -> list[dict]:
    rows = []
    for workers in (1, 2):
        out = work / f"check{workers}.json"
        row = _timed([sys.executable, "-m", "linksim", "check", str(plan), "--warden", "paper", "--trials",
                      "1000000", "--workers", str(workers), "-q", "-o", str(out)], work)
        doc = json.loads(out.read_text())
        slots = warden_trial_slots(doc)
        row.update(workers=workers, samples=doc["samples"], warden_trial_slots=slots, overall=doc["overall"],
                   per_core_wall=slots / row["wall_s"] / workers, per_cpu_s=slots / row["cpu_s"])
        rows.append(row)
    return rows


def fly_runs(plan: Path, work: Path, flights: int) -> list[dict]:
    from linksim.flight.cli import DEFAULT_MOCK_SPEEDUP

    rows = []
    plan_of_runs = [(None, flights), (DEFAULT_MOCK_SPEEDUP / 2, 1), (DEFAULT_MOCK_SPEEDUP * 1.5, 1)]
    for speedup, repeats in plan_of_runs:
        for _ in range(repeats):
            out = work / "flight.json"
            out.unlink(missing_ok=True)
            extra = [] if speedup is None else ["--speedup", f"{speedup:g}"]
            row = _timed([sys.executable, "-m", "linksim", "fly", str(plan), "-o", str(out), *extra], work)
            doc = json.loads(out.read_text()) if out.exists() else None
            row.update(speedup=DEFAULT_MOCK_SPEEDUP if speedup is None else speedup, default=speedup is None,
                       overall=doc["overall"] if doc else "not completed",
                       failed=[c["id"] for c in doc["checks"] if c["verdict"] != "PASS"] if doc else [])
            rows.append(row)
    return rows


def _markdown(result: dict) -> str:
    m = result["machine"]
    lines = ["# First-use benchmark: `linksim check` and `linksim fly` on the flight-ready default plan", "",
             f"flight-ready default prop plan (`planner solve --flight-ready`, N1 = N2 = 50); "
             f"{machine_sentence(m)} (wall times include waiting for a core, CPU time does not).", "",
             f"## `python -m linksim check plan.json --warden paper --trials 1000000` (target >= "
             f"{CHECK_TARGET_PER_CORE / 1e6:.0f} M warden trial-slots/s per core)", "",
             "| workers | warden trial-slots | samples (all jobs) | verdict | wall (s) | CPU (s) | load | "
             "M warden trial-slots/s per core (wall) | per CPU-second |", "|---|---|---|---|---|---|---|---|---|"]
    for r in result["check"]:
        lines.append(f"| {r['workers']} | {r['warden_trial_slots']:,} | {r['samples']:,} | {r['overall']} | "
                     f"{r['wall_s']:.2f} | {r['cpu_s']:.2f} | "
                     f"{r['load']:.2f} | {r['per_core_wall'] / 1e6:.1f} | {r['per_cpu_s'] / 1e6:.1f} |")
    worst = min(min(r["per_core_wall"], r["per_cpu_s"]) for r in result["check"])
    lines += ["", f"Slowest: {worst / 1e6:.1f} M warden trial-slots/s per core over the whole command (imports, worst-case "
              f"searches, simulation, statistics, writing): "
              f"{'meets' if worst >= CHECK_TARGET_PER_CORE else 'misses'} the target.", "",
              f"## `python -m linksim fly plan.json -o flight.json` on the built-in mock (target PASS in <= "
              f"{FLY_TARGET_S:.0f} s wall)", "",
              "| speed-up | default | verdict | not PASS | wall (s) | CPU (s) | load |", "|---|---|---|---|---|---|---|"]
    for r in result["fly"]:
        lines.append(f"| {r['speedup']:g} | {'yes' if r['default'] else ''} | {r['overall']} | "
                     f"{', '.join(r['failed']) or '-'} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | {r['load']:.2f} |")
    default = [r for r in result["fly"] if r["default"]]
    ok = all(r["overall"] == "PASS" and r["wall_s"] <= FLY_TARGET_S for r in default)
    lines += ["", f"Default speed-up: {sum(r['overall'] == 'PASS' for r in default)} of {len(default)} flights "
              f"PASS, slowest {max(r['wall_s'] for r in default):.1f} s wall: "
              f"{'meets' if ok else 'misses'} the target.", ""]
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flights", type=int, default=3, help="flights at the default speed-up (default 3)")
    parser.add_argument("-o", "--output", default=str(RESULTS))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        plan = work / "plan.json"  # solved as a user solves a plan for flight
        subprocess.run([sys.executable, "-m", "planner", "solve", "--flight-ready", "-o", str(plan)],
                       cwd=ROOT, check=True, capture_output=True, timeout=600)
        result = {"machine": machine(), "check": check_runs(plan, work), "fly": fly_runs(plan, work, args.flights)}
    write_result(Path(args.output), "first_use", result, _markdown(result))
    print(_markdown(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
