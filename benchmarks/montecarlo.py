"""Benchmark of the Monte-Carlo verifier.

Measures, on the default prop plan (N1 = N2 = 50):
- samples per second per core of the ``paper`` and ``instantaneous`` warden simulation jobs at 10^6
  trials per slot over all N1 slots (both placements: the searched worst position and warden
  positions uniform in the disk), on one worker and on two;
- peak resident memory of a full check at two trial counts (each in a fresh process), to show
  it is flat in the trial count;
- the wall time of ``python -m linksim check`` at its default settings.

Usage: ``python -m benchmarks.montecarlo [--trials N] [-o DIR]`` (default DIR: the repository's
``benchmarks/results``).
Writes ``montecarlo.json`` and ``montecarlo.md`` in the output directory.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import RESULTS, ROOT, machine, machine_sentence, write_result

TARGET_PER_CORE = 10e6


def _default_plan(path: Path) -> dict:
    from planner.plan import plan_to_dict, write_plan
    from planner.scenario import DEFAULT
    from planner.plan import solve_plan

    plan = solve_plan(DEFAULT, "prop")
    write_plan(plan, path)
    return plan_to_dict(plan)


def job_throughput(doc: dict, trials: int, workers: int) -> list[dict]:
    """Samples/s of each paper and instantaneous warden simulation job (trials x N1 samples each),
    the jobs as :func:`linksim.montecarlo.prepare_check` builds them for a check."""
    from linksim.montecarlo import make_settings, prepare_check
    from linksim.montecarlo.trial_workers import run_jobs

    settings = make_settings(trials=trials, wardens=("paper", "instantaneous"), workers=workers,
                             importance_sampling=False)
    jobs = prepare_check(doc, settings, "default prop plan").jobs
    rows = []
    for key, job in zip(jobs.keys, jobs.jobs):
        if key[0] not in ("worst", "disk"):
            continue
        samples = job.trials * job.slots
        t0, start = os.times(), time.perf_counter()
        run_jobs([job], seed=1, chunk=settings.chunk_size, workers=workers)
        wall, t1 = time.perf_counter() - start, os.times()
        # CPU seconds of this process and its workers: per-core speed even on a busy machine
        cpu = (t1.user - t0.user) + (t1.system - t0.system) + (t1.children_user - t0.children_user) \
            + (t1.children_system - t0.children_system)
        rows.append({"warden": key[1], "placement": key[0], "trials_per_slot": job.trials,
                     "slots": job.slots, "samples": samples, "workers": workers,
                     "wall_s": wall, "cpu_s": cpu, "samples_per_s": samples / wall,
                     "samples_per_s_per_core": samples / wall / workers,
                     "samples_per_cpu_s": samples / cpu})
    return rows


_RSS_CHILD = r"""
import json, sys, time
from planner.plan import read_plan_document
from linksim.montecarlo import check_plan, make_settings
doc = read_plan_document(sys.argv[1])
settings = make_settings(trials=int(sys.argv[2]), wardens=("paper", "instantaneous"), workers=1)
start = time.perf_counter()
out = check_plan(doc, settings)
wall = time.perf_counter() - start
# VmHWM is this process's own peak (ru_maxrss would carry the parent's peak across exec)
hwm = next(int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM:"))
print(json.dumps({"trials": int(sys.argv[2]), "samples": out["samples"], "wall_s": wall,
                  "peak_rss_MiB": hwm / 1024}))
"""


def peak_rss(plan_path: Path, trials: int) -> dict:
    """Peak RSS of a full check (paper + instantaneous wardens, one worker) in a fresh process."""
    out = subprocess.run([sys.executable, "-c", _RSS_CHILD, str(plan_path), str(trials)], cwd=ROOT,
                         check=True, capture_output=True, text=True, timeout=1800)
    return json.loads(out.stdout.strip().splitlines()[-1])


def default_cli_wall(plan_path: Path, out_dir: Path) -> dict:
    """Wall time of ``python -m linksim check PLAN`` at its default settings (two workers)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "linksim", "check", str(plan_path), "-o",
                           str(out_dir / "check.json"), "--quiet"],
                          capture_output=True, text=True, env=env, timeout=600)
    wall = time.perf_counter() - start
    return {"command": "python -m linksim check plan.json (defaults)", "wall_s": wall,
            "exit_code": proc.returncode, "output": proc.stdout.strip()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=1_000_000)
    parser.add_argument("--rss-trials", type=int, nargs=2, default=[100_000, 4_000_000])
    parser.add_argument("-o", "--output", default=str(RESULTS))
    args = parser.parse_args(argv)
    out_dir = Path(args.output)

    import numpy as np

    from planner.plan import software_versions

    with tempfile.TemporaryDirectory() as tmp:
        plan_path = Path(tmp) / "plan.json"
        doc = _default_plan(plan_path)
        throughput = job_throughput(doc, args.trials, 1) + job_throughput(doc, args.trials, 2)
        memory = [peak_rss(plan_path, n) for n in args.rss_trials]
        cli = default_cli_wall(plan_path, Path(tmp))

    per_core_1 = [r["samples_per_s_per_core"] for r in throughput if r["workers"] == 1]
    result = {
        "benchmark": "montecarlo",
        "machine": machine(),
        "software": software_versions(),
        "plan": "default prop plan (N1 = N2 = 50)",
        "target_samples_per_s_per_core": TARGET_PER_CORE,
        "throughput": throughput,
        "min_samples_per_s_per_core_one_worker": min(per_core_1),
        "meets_target": bool(min(per_core_1) >= TARGET_PER_CORE),
        "memory": memory,
        "memory_ratio": memory[1]["peak_rss_MiB"] / memory[0]["peak_rss_MiB"],
        "default_cli": cli,
        "numpy_version": np.__version__,
        "note": "A sample is one trial in one slot (one H0 and one H1 decision of the warden). "
                "Wall times include generator set-up, process start-up and tally merging. The "
                "machine's two cores are shared with other jobs (see machine.load_start), so the wall "
                "speed-up of two workers understates them; samples per CPU-second (this process "
                "and its workers) is the per-core speed independent of that load.",
    }
    write_result(out_dir, "montecarlo", result, markdown(result))
    print(markdown(result))
    return 0


def markdown(r: dict) -> str:
    lines = ["# Monte-Carlo verifier benchmark", "",
             f"{r['plan']}; {machine_sentence(r['machine'])}; numpy {r['numpy_version']}.",
             "", "## Throughput (target >= 10 M samples/s per core)", "",
             "| warden | placement | workers | samples | wall (s) | CPU (s) | M samples/s | "
             "M samples/s per core (wall) | M samples per CPU-second |",
             "|---|---|---|---|---|---|---|---|---|"]
    for t in r["throughput"]:
        lines.append(f"| {t['warden']} | {t['placement']} | {t['workers']} | {t['samples']:,} | "
                     f"{t['wall_s']:.2f} | {t['cpu_s']:.2f} | {t['samples_per_s'] / 1e6:.1f} | "
                     f"{t['samples_per_s_per_core'] / 1e6:.1f} | {t['samples_per_cpu_s'] / 1e6:.1f} |")
    verdict = "meets" if r["meets_target"] else "MISSES"
    lines += ["", f"Slowest simulation job on one worker: {r['min_samples_per_s_per_core_one_worker'] / 1e6:.1f} M "
                  f"samples/s per core: {verdict} the target.", "",
              "## Memory (full check, paper + instantaneous, one worker, fresh process)", "",
              "| trials per slot | samples | wall (s) | peak RSS (MiB) |", "|---|---|---|---|"]
    for m in r["memory"]:
        lines.append(f"| {m['trials']:,} | {m['samples']:,} | {m['wall_s']:.1f} | {m['peak_rss_MiB']:.1f} |")
    lines += ["", f"Peak RSS ratio between the two trial counts: {r['memory_ratio']:.3f} (flat = 1).", "",
              "## Default command", "",
              f"`{r['default_cli']['command']}`: {r['default_cli']['wall_s']:.1f} s wall "
              f"(exit code {r['default_cli']['exit_code']}: {r['default_cli']['output']}).", "",
              r["note"], ""]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
