"""Benchmark of the planner: the default ``prop`` solve and its cost over N.

Run from the repository root: ``python -m benchmarks.planner_speed [--repeats K] [--baseline DIR]``;
writes ``planner.json`` and ``planner.md`` into ``benchmarks/results``.

The default solve is timed as the whole command ``python -m planner solve`` (imports, worker
processes and the plan write included), with the CPU time of the command and its workers and
the share of it spent inside Clarabel. The cost over N is measured after import, one process.
For each N it also times single trajectory steps under both compile modes, which is how
:data:`DPP_MAX_SLOTS` was chosen.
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
from planner.plan import solve_plan
from planner.solvers.options import SolveOptions
from planner.solvers.schemes import straight_start
from planner.solvers.trajectory import DPP_MAX_SLOTS, TrajectorySCA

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


def _prop_once(scenario) -> dict:
    t0 = time.perf_counter()
    plan = solve_plan(scenario, "prop", SolveOptions(workers=available_cores()))
    wall = time.perf_counter() - t0
    s = plan.solver
    return {"wall_s": wall, "solver_s": s["solver_time"], "iterations": s["iterations"],
            "solver_share": s["solver_time"] / wall, "cse": plan.evaluation().cse,
            "per_iteration_s": wall / s["iterations"]}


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


def _scaling_rows(sizes, echo) -> list[dict]:
    """The default prop solve at each N (one process, after import) and single steps' costs."""
    scaling = []
    for n in sizes:
        sc = DEFAULT.replace(N1=n // 2, N2=n - n // 2)
        row = {"N": n, **_prop_once(sc), "step": _step_costs(sc)}
        row["compile_mode"] = "dpp" if n <= DPP_MAX_SLOTS else "rebuild"
        scaling.append(row)
        echo(f"N = {n}: {row['wall_s']:.2f} s wall, {row['iterations']} iterations, "
             f"{row['per_iteration_s'] * 1e3:.1f} ms/iteration ({row['compile_mode']}); one step: "
             f"dpp first {row['step']['dpp']['first_s']:.2f} s then {row['step']['dpp']['repeat_s']:.3f} s, "
             f"rebuild {row['step']['rebuild']['repeat_s']:.3f} s")
    return scaling


def run_benchmark(sizes=(100, 200, 400), repeats: int = 3, echo=print,
                  results_dir: Path | None = RESULTS, baseline: Path | None = None,
                  baseline_label: str | None = None) -> dict:
    """Run the benchmark; writes ``planner.json`` and ``planner.md`` into ``results_dir``.

    ``baseline``: a checkout of the previous release (``baseline_label`` names it in the
    report) whose ``python -m planner solve`` runs alternately with this one's, so that both
    see the same machine: a shared VM's speed drifts by tens of per cent within minutes.
    """
    warnings.filterwarnings("ignore", message="Solution may be inaccurate")
    load_before = os.getloadavg()
    default_runs, baseline_runs, flight_runs = [], [], []
    for k in range(repeats):
        default_runs.append(_command_once())
        echo(f"python -m planner solve, run {k + 1}: {default_runs[-1]['wall_s']:.2f} s wall, "
             f"{default_runs[-1]['cpu_s']:.2f} s CPU, {default_runs[-1]['solver_share']:.0%} of it in Clarabel, "
             f"{default_runs[-1]['iterations']} iterations, φ {default_runs[-1]['cse']:.3f}")
        # the relay position error and the wind (their own cones and parameters), alternately with
        # the default so that both see the same machine
        flight_runs.append(_command_once(FLIGHT_RUN))
        echo(f"  with {' '.join(FLIGHT_RUN)}: {flight_runs[-1]['wall_s']:.2f} s wall, "
             f"{flight_runs[-1]['iterations']} iterations, φ {flight_runs[-1]['cse']:.3f}")
        if baseline is not None:
            baseline_runs.append(_command_once(checkout=baseline))
            echo(f"  the previous release, run {k + 1}: {baseline_runs[-1]['wall_s']:.2f} s wall, "
                 f"φ {baseline_runs[-1]['cse']:.3f}")
    unlimited = [_command_once(("--set", "a_max=none")) for _ in range(repeats)]
    echo(f"default prop without the acceleration limit (the paper as published): "
         f"{np.median([r['wall_s'] for r in unlimited]):.2f} s median wall")
    scaling = _scaling_rows(sizes, echo)
    ns = [r["N"] for r in scaling]
    walls = [r["wall_s"] for r in default_runs]
    results = {
        "machine": {"cpu_count": available_cores(), "platform": platform.platform(),
                    "processor": platform.processor(), "threads": os.environ.get("OMP_NUM_THREADS", "unset")},
        "software": software_versions(),
        "default_prop": {
            "runs": default_runs,
            "wall_s_median": float(np.median(walls)),
            "solver_share_median": float(np.median([r["solver_share"] for r in default_runs])),
            "solver_share_ao_median": float(np.median([r["solver_share_ao"] or 0.0 for r in default_runs])),
            "iterations": default_runs[0]["iterations"],
            "targets": {"wall_s": 5.0, "wall_s_aim": 3.0, "solver_share": 0.5},
            "load_average_before": load_before,
        },
        "previous_release": None if baseline is None else {
            "checkout": baseline_label or str(baseline), "runs": baseline_runs,
            "wall_s_median": float(np.median([r["wall_s"] for r in baseline_runs])),
        },
        "flight_ready": {
            "arguments": list(FLIGHT_RUN), "runs": flight_runs,
            "wall_s_median": float(np.median([r["wall_s"] for r in flight_runs])),
            "ratio_to_default": float(np.median([r["wall_s"] for r in flight_runs]) / np.median(walls)),
            "target_ratio": 1.5,
        },
        "default_prop_unlimited_acceleration": {
            "runs": unlimited,
            "wall_s_median": float(np.median([r["wall_s"] for r in unlimited])),
            "solver_share_median": float(np.median([r["solver_share"] for r in unlimited])),
            "solver_share_ao_median": float(np.median([r["solver_share_ao"] or 0.0 for r in unlimited])),
        },
        "scaling": scaling,
        "exponents": {"wall_vs_N": _slope(ns, [r["wall_s"] for r in scaling]),
                      "per_iteration_vs_N": _slope(ns, [r["per_iteration_s"] for r in scaling]),
                      "target": 1.3},
        "dpp_max_slots": DPP_MAX_SLOTS,
    }
    echo(f"exponents: wall ~ N^{results['exponents']['wall_vs_N']:.2f}, per iteration ~ "
         f"N^{results['exponents']['per_iteration_vs_N']:.2f}")
    if results_dir is not None:
        write_text_atomic(results_dir / "planner.json", json.dumps(results, indent=1) + "\n")
        write_text_atomic(results_dir / "planner.md", markdown_summary(results))
        echo(f"wrote {results_dir / 'planner.json'} and {results_dir / 'planner.md'}")
    return results


def _walls(measured: dict) -> str:
    """The wall times of ``measured``'s runs and their median, s, as the summary states them."""
    walls = ", ".join(f"{r['wall_s']:.2f}" for r in measured["runs"])
    return f"{walls} s, median {measured['wall_s_median']:.2f} s"


def markdown_summary(results: dict) -> str:
    d = results["default_prop"]
    lines = [
        "# Planner benchmark", "",
        f"Machine: {results['machine']['cpu_count']} cores, {results['machine']['platform']}; "
        f"cvxpy {results['software']['cvxpy']}, clarabel {results['software']['clarabel']}.",
        "Regenerate with `python -m benchmarks.planner_speed [--repeats K] [--baseline DIR --baseline-label TEXT]`. "
        "The quality of the plans (φ point by point, "
        "which start won) is in `planner-quality.md`.", "",
        f"Load average before the runs: {', '.join(f'{x:.1f}' for x in d.get('load_average_before', ()))} "
        "(the wall times are upper bounds on a busy machine).", "",
        "## `python -m planner solve` on the defaults, the whole command", "",
        "Wall time from start to the plan written (imports and worker processes included); CPU is the "
        "command's and its workers' (the operating system's count); AO CPU is what the processes "
        "solving spent in the AO runs (each run's process time, summed: Python start-up and imports "
        "excluded); the Clarabel shares are the time inside Clarabel (its setup and its solve, over the "
        "trajectory steps and the closest-flyable projections: the steps hand Clarabel the new numbers "
        "directly, `planner/solvers/direct_clarabel.py`) over each.", "",
        "| run | wall (s) | CPU (s) | in Clarabel | AO CPU (s) | in Clarabel | workers | AO iterations | "
        "φ (bit/s/J) | start that won |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for k, r in enumerate(d["runs"], 1):
        ao_cpu = f"{r['ao_cpu_s']:.2f} | {r['solver_share_ao']:.0%}" if r.get("ao_cpu_s") else "— | —"
        lines.append(f"| {k} | {r['wall_s']:.2f} | {r['cpu_s']:.2f} | {r['solver_share']:.0%} | {ao_cpu} | "
                     f"{r['workers']} | {r['iterations']} | {r['cse']:.3f} | {r['winner']} |")
    u = results["default_prop_unlimited_acceleration"]
    lines += ["", f"Median wall {d['wall_s_median']:.2f} s (target <= 5 s, aim 3 s); median share in Clarabel "
                  f"{d['solver_share_median']:.0%} of the command's CPU, {d['solver_share_ao_median']:.0%} of "
                  "the solver processes' AO CPU (target >= 50%)."]
    previous = results.get("previous_release")
    if previous:
        lines.append(f"The previous release ({previous['checkout']}), run alternately with these runs on "
                     f"the same machine: {_walls(previous)}, φ "
                     f"{previous['runs'][0]['cse']:.3f}; this release takes "
                     f"{d['wall_s_median'] / previous['wall_s_median']:.0%} of its time.")
    f = results.get("flight_ready")
    if f:
        lines.append(f"The flight-ready solve (`python -m planner solve {' '.join(f['arguments'])}`: certified, "
                     f"r_R = 5 m, a_max = 4 m/s², wind (2, 6) m/s), run alternately with these runs: "
                     f"{_walls(f)}, "
                     f"{f['ratio_to_default']:.2f}x the default's (target <= {f['target_ratio']:g}x), "
                     f"{f['runs'][0]['iterations']} AO iterations, φ {f['runs'][0]['cse']:.3f}.")
    lines += [f"The same command without the acceleration limit (`--set a_max=none`, the paper as published): "
              f"median wall {u['wall_s_median']:.2f} s, {u['solver_share_median']:.0%} of its CPU and "
              f"{u['solver_share_ao_median']:.0%} of its AO CPU in Clarabel.", "",
              "## Cost over N = N1 + N2", "",
              "| N | mode | wall (s) | iterations | ms / iteration | DPP compile and first step (s) | DPP re-solve (s) | rebuild step (s) |",
              "|---|---|---|---|---|---|---|---|"]
    for r in results["scaling"]:
        lines.append(f"| {r['N']} | {r['compile_mode']} | {r['wall_s']:.2f} | {r['iterations']} | "
                     f"{r['per_iteration_s'] * 1e3:.1f} | {r['step']['dpp']['first_s']:.2f} | "
                     f"{r['step']['dpp']['repeat_s']:.3f} | {r['step']['rebuild']['repeat_s']:.3f} |")
    e = results["exponents"]
    lines += ["", f"Fitted growth: wall ~ N^{e['wall_vs_N']:.2f}, cost per AO iteration ~ "
                  f"N^{e['per_iteration_vs_N']:.2f} (target about N^1.3).",
              f"DPP is used up to N = {results['dpp_max_slots']}: above that its one-off compile "
              "(~N²) costs more than re-canonicalizing every solve.", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = OneLineArgumentParser(prog="python -m benchmarks.planner_speed",
                                   description="Measure the default prop solve and its cost over N = N1 + N2.")
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 200, 400], metavar="N")
    parser.add_argument("--repeats", type=positive_int, default=3, metavar="K")
    baseline_args(parser)
    args = parser.parse_args(argv)
    checked_outputs(parser, args)
    if any(n < 2 for n in args.sizes):
        parser.error("--sizes: every size N must be >= 2")
    run_benchmark(sizes=args.sizes, repeats=args.repeats, echo=print, results_dir=args.results_dir,
                  baseline=args.baseline, baseline_label=args.baseline_label)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
