"""Benchmark of the planner: the default ``prop`` solve and its cost over N.

Run from the repository root: ``python -m benchmarks.planner_speed [--repeats K] [--baseline DIR]``;
writes ``planner.json`` and ``planner.md`` into ``benchmarks/results``.

Each solve is timed as the whole command ``python -m planner solve`` (imports, worker processes
and the plan write included): on the defaults, without the acceleration limit, flight-ready, and
at other N; each run is followed by the previous release's (``--baseline``) on the same machine.
Single trajectory steps are timed after import, one process, for the DPP path and for cvxpy's
own re-canonicalizing solve.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from benchmarks.common import RESULTS
from benchmarks.planner_quality import baseline_args, checked_outputs, run_in_checkout
from foundation.io import write_text_atomic
from foundation.processes import available_cores
from foundation.cli import OneLineArgumentParser, positive_int
from planner.design import evaluate
from planner.plan import software_versions
from planner.scenario import DEFAULT
from planner.solvers.schemes import straight_start
from planner.solvers.trajectory import TrajectorySCA

#: The flight-ready solve timed beside the default: relay position error and wind.
FLIGHT_RUN = ("--flight-ready", "--set", "wind=2,6")


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _command_once(extra: tuple[str, ...] = (), checkout: Path | None = None) -> dict:
    """``python -m planner solve`` on the defaults as a user runs it: wall, CPU and Clarabel time.
    ``checkout``: run that checkout's planner (e.g. the previous release) with this interpreter."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "plan.json"
        cpu0, t0 = _children_cpu_s(), time.perf_counter()
        run_in_checkout([sys.executable, "-m", "planner", "solve", *extra, "-o", str(out)], checkout,
                        check=True)
        wall, cpu = time.perf_counter() - t0, _children_cpu_s() - cpu0
        doc = json.loads(out.read_text())
    s = doc["solver"]
    return {"wall_s": wall, "cpu_s": cpu, "solver_s": s["solver_time"], "solve_wall_s": s["wall_time"],
            "iterations": s["iterations"], "workers": s.get("workers"),
            "solver_share": s["solver_time"] / cpu, "ao_cpu_s": s.get("cpu_time"),
            "solver_share_ao": s["solver_time"] / s["cpu_time"] if s.get("cpu_time") else None,
            "cse": doc["metrics"]["cse"],
            "winner": next((x["start"] for x in doc.get("starts", []) if x.get("used")), "")}


def _step_costs(scenario, steps: int = 3) -> dict:
    """Single trajectory steps under both compile modes: the first one with the compile (the
    DPP map is built when the step is constructed), then the median of the repeats, s."""
    design = straight_start(scenario)
    phi = evaluate(scenario, design).cse
    out = {}
    for mode in ("dpp", "rebuild"):
        t0 = time.perf_counter()
        sca = TrajectorySCA(scenario, mode)
        times = []
        for _ in range(steps):
            sca.step(design, phi)
            times.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
        out[mode] = {"first_s": times[0], "repeat_s": float(np.median(times[1:]))}
    return out


def _slope(ns, values) -> float:
    return float(np.polyfit(np.log(ns), np.log(values), 1)[0])


def figures(sizes) -> list[dict]:
    """What is timed: the whole command on the defaults, without the acceleration limit, the
    flight-ready solve and the default at other N, each with its target wall time (s)."""
    out = [{"name": "default", "args": [], "target_s": 1.5},
           {"name": "a_max = none", "args": ["--set", "a_max=none"], "target_s": 1.2},
           {"name": "flight-ready", "args": list(FLIGHT_RUN), "target_s": None}]
    targets = {400: 8.0, 1000: 40.0}
    for n in sizes:
        if n != DEFAULT.N:
            out.append({"name": f"N = {n}", "N": n, "target_s": targets.get(n),
                        "args": ["--set", f"N1={n // 2}", "--set", f"N2={n - n // 2}"]})
    return out


def _median(runs: list[dict], key: str = "wall_s") -> float:
    return float(np.median([r[key] for r in runs]))


def _timed_alternately(figure: dict, repeats: int, baseline: Path | None, echo) -> dict:
    """``figure``'s command ``repeats`` times, each run followed by the previous release's."""
    runs, previous = [], []
    for k in range(repeats):
        runs.append(_command_once(tuple(figure["args"])))
        echo(f"{figure['name']}, run {k + 1}: {runs[-1]['wall_s']:.2f} s wall, {runs[-1]['iterations']} "
             f"iterations, φ {runs[-1]['cse']:.3f}")
        if baseline is not None:
            previous.append(_command_once(tuple(figure["args"]), checkout=baseline))
            echo(f"  the previous release: {previous[-1]['wall_s']:.2f} s wall, φ {previous[-1]['cse']:.3f}")
    row = {**figure, "runs": runs, "wall_s_median": _median(runs),
           "solver_share_ao_median": float(np.median([r["solver_share_ao"] or 0.0 for r in runs]))}
    if previous:
        row["previous"] = {"runs": previous, "wall_s_median": _median(previous)}
    return row


def run_benchmark(sizes=(200, 400, 1000), repeats: int = 3, scaling_repeats: int = 1, echo=print,
                  results_dir: Path | None = RESULTS, baseline: Path | None = None,
                  baseline_label: str | None = None) -> dict:
    """Run the benchmark; writes ``planner.json`` and ``planner.md`` into ``results_dir``.

    ``baseline``: a checkout of the previous release (``baseline_label`` names it in the
    report) whose ``python -m planner solve`` runs alternately with this one's, so that both
    see the same machine: a shared VM's speed drifts by tens of per cent within minutes.
    """
    warnings.filterwarnings("ignore", message="Solution may be inaccurate")
    load_before = os.getloadavg()
    timed = [_timed_alternately(f, scaling_repeats if "N" in f else repeats, baseline, echo)
             for f in figures(sizes)]
    steps = []
    for n in (DEFAULT.N, *sizes):
        steps.append({"N": n, **_step_costs(DEFAULT.replace(N1=n // 2, N2=n - n // 2))})
        echo(f"N = {n}: one DPP step {steps[-1]['dpp']['repeat_s']:.3f} s (compile and first "
             f"{steps[-1]['dpp']['first_s']:.2f} s), rebuilt {steps[-1]['rebuild']['repeat_s']:.3f} s")
    by_n = [(DEFAULT.N, timed[0])] + [(f["N"], f) for f in timed if "N" in f]
    per_iteration = [f["wall_s_median"] / f["runs"][0]["iterations"] for _, f in by_n]
    results = {
        "machine": {"cpu_count": available_cores(), "platform": platform.platform(),
                    "processor": platform.processor(), "threads": os.environ.get("OMP_NUM_THREADS", "unset")},
        "software": software_versions(),
        "load_average_before": load_before, "load_average_after": os.getloadavg(),
        "previous_release": None if baseline is None else baseline_label or str(baseline),
        "figures": timed, "steps": steps,
        "solver_share_target": 0.85,
        "exponents": {"wall_vs_N": _slope([n for n, _ in by_n], [f["wall_s_median"] for _, f in by_n]),
                      "per_iteration_vs_N": _slope([n for n, _ in by_n], per_iteration)},
    }
    if results_dir is not None:
        write_text_atomic(results_dir / "planner.json", json.dumps(results, indent=1) + "\n")
        write_text_atomic(results_dir / "planner.md", markdown_summary(results))
        echo(f"wrote {results_dir / 'planner.json'} and {results_dir / 'planner.md'}")
    return results


def _figure_row(f: dict) -> str:
    walls = ", ".join(f"{r['wall_s']:.2f}" for r in f["runs"])
    previous = f.get("previous")
    before = (f"{previous['wall_s_median']:.2f} | {f['wall_s_median'] / previous['wall_s_median']:.0%}"
              if previous else "— | —")
    target = "—" if f["target_s"] is None else (
        f"<= {f['target_s']:g} s: {'met' if f['wall_s_median'] <= f['target_s'] else 'missed'}")
    r = f["runs"][0]
    return (f"| {f['name']} | {walls} | {f['wall_s_median']:.2f} | {before} | {target} | "
            f"{f['solver_share_ao_median']:.0%} | {r['iterations']} | {r['cse']:.3f} | {r['winner']} |")


def markdown_summary(results: dict) -> str:
    load = results["load_average_before"], results["load_average_after"]
    lines = [
        "# Planner benchmark", "",
        f"Machine: {results['machine']['cpu_count']} cores, {results['machine']['platform']}; "
        f"cvxpy {results['software']['cvxpy']}, clarabel {results['software']['clarabel']}.",
        "Regenerate with `python -m benchmarks.planner_speed [--repeats K] [--baseline DIR --baseline-label TEXT]`. "
        "The quality of the plans (φ point by point, which start won) is in `planner-quality.md`.", "",
        f"Load average before the runs {load[0][0]:.1f}, after {load[1][0]:.1f} (the wall times are upper "
        "bounds on a busy machine).", "",
        "## `python -m planner solve`, the whole command", "",
        "Wall time from start to the plan written (imports, worker processes and the plan write "
        "included), each run of this release followed by one of the previous release "
        f"({results['previous_release'] or 'not run'}) on the same machine. *In Clarabel* is the time "
        "inside Clarabel (its setup and solve, over the trajectory steps and the closest-flyable "
        "projections) over the CPU the solver processes spent in the AO runs (target >= "
        f"{results['solver_share_target']:.0%}).", "",
        "| solve | wall, each run (s) | median (s) | previous release (s) | this / previous | target | "
        "in Clarabel | AO iterations | φ (bit/s/J) | start that won |",
        "|---|---|---|---|---|---|---|---|---|---|",
        *(_figure_row(f) for f in results["figures"]), "",
        "## One trajectory step over N = N1 + N2", "",
        "One process, after import, from the straight line: the DPP step (compiled once per scenario, "
        "then the new numbers handed to Clarabel) and cvxpy's own re-canonicalizing solve, the "
        "reference path.", "",
        "| N | DPP compile and first step (s) | DPP step (s) | re-canonicalized step (s) |",
        "|---|---|---|---|",
        *(f"| {r['N']} | {r['dpp']['first_s']:.2f} | {r['dpp']['repeat_s']:.3f} | {r['rebuild']['repeat_s']:.3f} |"
          for r in results["steps"]), "",
        f"Fitted growth of the whole command: wall ~ N^{results['exponents']['wall_vs_N']:.2f}, wall per AO "
        f"iteration ~ N^{results['exponents']['per_iteration_vs_N']:.2f}.", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = OneLineArgumentParser(prog="python -m benchmarks.planner_speed",
                                   description="Measure the default prop solve and its cost over N = N1 + N2.")
    parser.add_argument("--sizes", type=int, nargs="+", default=[200, 400, 1000], metavar="N")
    parser.add_argument("--repeats", type=positive_int, default=3, metavar="K",
                        help="runs of each solve at the default N (default 3)")
    parser.add_argument("--scaling-repeats", type=positive_int, default=1, metavar="K",
                        help="runs of each solve at the other N (default 1)")
    baseline_args(parser)
    args = parser.parse_args(argv)
    checked_outputs(parser, args)
    if any(n < 2 for n in args.sizes):
        parser.error("--sizes: every size N must be >= 2")
    run_benchmark(sizes=args.sizes, repeats=args.repeats, scaling_repeats=args.scaling_repeats,
                  echo=print, results_dir=args.results_dir,
                  baseline=args.baseline, baseline_label=args.baseline_label)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
