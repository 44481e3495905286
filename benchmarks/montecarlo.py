"""Benchmark of the Monte-Carlo verifier.

Measures, on the default prop plan (N1 = N2 = 50):
- samples per second per core of the ``paper`` and ``instantaneous`` warden simulation jobs at 10^6
  trials per slot over all N1 slots (both placements: the searched worst position and warden
  positions uniform in the disk), on one worker and on two;
- peak resident memory of a full check at two trial counts (each in a fresh process), to show
  it is flat in the trial count;
- the wall time of ``python -m linksim check`` at its default settings;
- the whole command ``python -m linksim check plan.json --warden paper --trials T --workers 2``
  for T = 1000 (the fixed cost) and 10^6, each in a fresh process as a user types it, with
  warden trial-slots per second per core over the whole command (:func:`benchmarks.common.warden_trial_slots`
  / (wall x 2 workers); targets >= 12 M per core and <= 0.5 s fixed), its import time
  (``python -X importtime``, the top-level modules summed) and, with ``--baseline DIR``, the same
  for a checkout of the previous release, run alternately with this one; the two write the
  same check document (compared byte for byte).

Usage: ``python -m benchmarks.montecarlo [--trials N] [--repeats K] [--baseline DIR
[--baseline-label TEXT]] [--results-dir DIR]`` (default DIR: the repository's ``benchmarks/results``);
``--commands-only`` measures the whole commands alone.
Writes ``montecarlo.json`` and ``montecarlo.md`` in the output directory.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import ROOT, machine, machine_sentence, warden_trial_slots, write_result
from benchmarks.planner_quality import baseline_args, checked_outputs, run_in_checkout

TARGET_PER_CORE = 10e6
#: Targets of the whole command: warden trial-slots per second per core at 10^6 trials, and the
#: wall time at 1000 trials (the fixed cost: start-up, worst-case searches, statistics, writing).
TARGET_COMMAND_PER_CORE = 12e6
TARGET_FIXED_S = 0.5
#: Trials per slot of the timed whole commands, and the workers they use.
COMMAND_TRIALS = (1000, 1_000_000)
COMMAND_WORKERS = 2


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


def _check_command(plan_path: Path, trials: int, out: Path, extra=()) -> list[str]:
    return [sys.executable, *extra, "-m", "linksim", "check", str(plan_path), "--warden", "paper", "--trials",
            str(trials), "--workers", str(COMMAND_WORKERS), "-q", "-o", str(out)]


def whole_command(plan_path: Path, out_dir: Path, checkout: Path, trials: int) -> dict:
    """One ``python -m linksim check`` of ``checkout`` in a fresh process: wall and CPU time (it
    and its workers), warden trial-slots per second per core, and the SHA-256 of its document."""
    out = out_dir / f"check-{trials}.json"
    out.unlink(missing_ok=True)
    before, start = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
    run = run_in_checkout(_check_command(plan_path, trials, out), checkout)
    wall, after = time.perf_counter() - start, resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if run.returncode not in (0, 1, 3):
        raise RuntimeError(f"{checkout}: linksim check failed: {run.stderr.strip().splitlines()[-1:]}")
    data = out.read_bytes()
    slots = warden_trial_slots(json.loads(data))
    return {"trials": trials, "wall_s": wall, "cpu_s": cpu, "load": os.getloadavg()[0], "exit_code": run.returncode,
            "warden_trial_slots": slots, "per_core_wall": slots / (wall * COMMAND_WORKERS),
            "per_cpu_s": slots / cpu, "document_sha256": hashlib.sha256(data).hexdigest()}


def import_time(plan_path: Path, out_dir: Path, checkout: Path) -> float:
    """Seconds ``python -X importtime`` reports for the top-level imports of a 1000-trial check."""
    run = run_in_checkout(_check_command(plan_path, 1000, out_dir / "importtime.json", ("-X", "importtime")), checkout)
    top = [int(m.group(1)) for m in re.finditer(r"^import time:\s+\d+ \|\s+(\d+) \| (?! )", run.stderr, re.M)]
    return sum(top) / 1e6


def command_runs(plan_path: Path, work: Path, repeats: int, baseline: Path | None, echo=print) -> dict:
    """The whole commands of this checkout and, alternately, of ``baseline``, ``repeats`` times
    each after one untimed warm-up (bytecode caches written, as in any installed copy)."""
    trees = {"this": ROOT, **({"previous": baseline} if baseline is not None else {})}
    for name, tree in trees.items():
        (work / name).mkdir(exist_ok=True)
        whole_command(plan_path, work / name, tree, 1000)
    runs = {name: [] for name in trees}
    for k in range(repeats):
        for name, tree in trees.items():
            row = {"imports_s": import_time(plan_path, work / name, tree)}
            for trials in COMMAND_TRIALS:
                row[str(trials)] = whole_command(plan_path, work / name, tree, trials)
            runs[name].append(row)
            echo(f"{name}, run {k + 1}: " + ", ".join(
                f"{t} trials {row[str(t)]['wall_s']:.2f} s" for t in COMMAND_TRIALS) + f", imports {row['imports_s']:.2f} s")
    return {name: _command_summary(rows) for name, rows in runs.items()}


def _command_summary(rows: list[dict]) -> dict:
    """Medians over the repeats of one checkout, and its runs."""
    out = {"runs": rows, "imports_s": float(np.median([r["imports_s"] for r in rows]))}
    for trials in COMMAND_TRIALS:
        cells = [r[str(trials)] for r in rows]
        out[str(trials)] = {key: float(np.median([c[key] for c in cells]))
                            for key in ("wall_s", "cpu_s", "per_core_wall", "per_cpu_s")}
        out[str(trials)]["document_sha256"] = sorted({c["document_sha256"] for c in cells})
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=1_000_000)
    parser.add_argument("--rss-trials", type=int, nargs=2, default=[100_000, 4_000_000])
    parser.add_argument("--repeats", type=int, default=3, help="runs of each whole command per checkout (default 3)")
    parser.add_argument("--commands-only", action="store_true", help="measure the whole commands alone")
    baseline_args(parser)
    args = parser.parse_args(argv)
    checked_outputs(parser, args)
    # the timed commands run as an installed copy does: with bytecode caches (written by the warm-up)
    os.environ.pop("PYTHONDONTWRITEBYTECODE", None)

    from planner.plan import software_versions

    result = {"benchmark": "montecarlo",
              "machine": machine(),
              "software": software_versions(), "plan": "default prop plan (N1 = N2 = 50)"}
    with tempfile.TemporaryDirectory() as tmp:
        plan_path = Path(tmp) / "plan.json"
        doc = _default_plan(plan_path)
        if not args.commands_only:
            throughput = job_throughput(doc, args.trials, 1) + job_throughput(doc, args.trials, 2)
            memory = [peak_rss(plan_path, n) for n in args.rss_trials]
            per_core_1 = [r["samples_per_s_per_core"] for r in throughput if r["workers"] == 1]
            result.update({
                "target_samples_per_s_per_core": TARGET_PER_CORE, "throughput": throughput,
                "min_samples_per_s_per_core_one_worker": min(per_core_1),
                "meets_target": bool(min(per_core_1) >= TARGET_PER_CORE), "memory": memory,
                "memory_ratio": memory[1]["peak_rss_MiB"] / memory[0]["peak_rss_MiB"],
                "default_cli": default_cli_wall(plan_path, Path(tmp))})
        result["commands"] = command_runs(plan_path, Path(tmp), args.repeats, args.baseline)
    result["machine"]["load_end"] = os.getloadavg()[0]
    result.update({
        "previous_release": None if args.baseline is None else (args.baseline_label or str(args.baseline)),
        "command_workers": COMMAND_WORKERS, "target_command_per_core": TARGET_COMMAND_PER_CORE,
        "target_fixed_s": TARGET_FIXED_S, "numpy_version": np.__version__,
        "note": "A sample, or trial-slot, is one trial in one slot of one simulation job (one H0 and one H1 "
                "decision of the warden). The whole commands count warden trial-slots, warden trials per "
                "slot x N1 (benchmarks.common.warden_trial_slots), over the wall time from process start "
                "to the document written, per worker process. Wall times include generator set-up, process "
                "start-up and tally merging. The machine's two cores are shared with other jobs (see "
                "load_start), so the wall speed-up of two workers understates them; samples per "
                "CPU-second (this process and its workers) is the per-core speed independent of that load."})
    write_result(args.results_dir, "montecarlo", result, markdown(result))
    print(markdown(result))
    return 0


def markdown(r: dict) -> str:
    m = r["machine"]
    lines = ["# Monte-Carlo verifier benchmark", "",
             f"{r['plan']}; {machine_sentence(m)}, at the end {m['load_end']:.2f}; numpy {r['numpy_version']}.", ""]
    lines += _commands_markdown(r)
    if "throughput" in r:
        lines += _jobs_markdown(r)
    lines += [r["note"], ""]
    return "\n".join(lines)


def _commands_markdown(r: dict) -> list[str]:
    """The whole commands, this checkout and the previous release side by side."""
    c, workers = r["commands"], r["command_workers"]
    names = [("this", "this code")] + ([("previous", f"previous release ({r['previous_release']})")]
                                       if "previous" in c else [])
    lines = [f"## Whole command `python -m linksim check plan.json --warden paper --trials T --workers {workers}`", "",
             f"Targets: >= {r['target_command_per_core'] / 1e6:.0f} M warden trial-slots/s per core at T = 10^6, "
             f"<= {r['target_fixed_s']:g} s at T = 1000. Medians of {len(c['this']['runs'])} runs per checkout, "
             "run alternately; wall time from process start to the document written.", "",
             "| code | imports (s) | T = 1000: wall (s) | CPU (s) | T = 10^6: wall (s) | CPU (s) | "
             "M warden trial-slots/s per core (wall) | per CPU-second |", "|---|---|---|---|---|---|---|---|"]
    for key, label in names:
        small, big = c[key]["1000"], c[key]["1000000"]
        lines.append(f"| {label} | {c[key]['imports_s']:.2f} | {small['wall_s']:.2f} | {small['cpu_s']:.2f} | "
                     f"{big['wall_s']:.2f} | {big['cpu_s']:.2f} | {big['per_core_wall'] / 1e6:.1f} | "
                     f"{big['per_cpu_s'] / 1e6:.1f} |")
    this = c["this"]
    lines += ["", f"This code: {this['1000000']['per_core_wall'] / 1e6:.1f} M warden trial-slots/s per core "
                  f"({'meets' if this['1000000']['per_core_wall'] >= r['target_command_per_core'] else 'misses'} "
                  f"the target), fixed cost {this['1000']['wall_s']:.2f} s "
                  f"({'meets' if this['1000']['wall_s'] <= r['target_fixed_s'] else 'misses'} the target)."]
    if "previous" in c:
        prev = c["previous"]
        same = all(len(this[t]["document_sha256"]) == 1 and this[t]["document_sha256"] == prev[t]["document_sha256"]
                   for t in ("1000", "1000000"))
        lines += [f"Against the previous release: {this['1000']['wall_s'] / prev['1000']['wall_s']:.2f} of its "
                  f"wall time at T = 1000, {this['1000000']['wall_s'] / prev['1000000']['wall_s']:.2f} at T = 10^6; "
                  f"the check documents are {'byte-identical' if same else 'DIFFERENT'}."]
    return lines + [""]


def _jobs_markdown(r: dict) -> list[str]:
    """The simulation jobs alone, the memory and the default command."""
    lines = ["## Simulation jobs alone (target >= 10 M samples/s per core)", "",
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
              f"(exit code {r['default_cli']['exit_code']}: {r['default_cli']['output']}).", ""]
    return lines


if __name__ == "__main__":
    raise SystemExit(main())
