"""Quality table of the planner: how good Prop's plan is, point by point, and what won.

For every point of a one-axis-at-a-time grid around the default scenario (T, ε, P̂, r_W = r_E),
with and without the acceleration limit, it measures in one run:

- Prop as shipped (every start of the portfolio run to convergence) — φ, the start that won,
  wall time, AO iterations;
- Ben1 at every α of the held-start grid, to convergence — Prop must not be below any;
- the best of K random smooth feasible starts (:mod:`benchmarks.random_starts`, seeded), each
  run to convergence by the same AO — Prop should not be more than 0.1 % below it;
- optionally the previous release (``baseline``: a checkout of it, solved in a subprocess with
  the same interpreter) — "today's value".

Written to ``benchmarks/results/planner-quality.{json,md}`` by ``python -m benchmarks.planner_quality``
(from the repository root).
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import RESULTS
from benchmarks.random_starts import run_random_starts
from foundation.io import FileError, ensure_writable_directory, write_text_atomic
from foundation.processes import available_cores
from foundation.cli import OneLineArgumentParser, positive_int, worker_count
from planner.plan import software_versions
from planner.scenario import DEFAULT
from planner.plan import solve_plan
from planner.solvers.options import SolveOptions
from foundation.processes import die_with_parent
from planner.solvers.portfolio import HOLD_ALPHAS


#: The grid: each axis varied alone around the default scenario.
AXES: dict[str, tuple] = {
    "T": (20.0, 30.0, 50.0, 70.0, 100.0, 120.0, 150.0, 200.0, 300.0),
    "eps": (0.001, 0.005, 0.01, 0.05, 0.1),
    "P_J_max": (0.25, 0.5, 1.0, 2.0, 4.0),
    "r_W=r_E": (0.0, 10.0, 20.0, 30.0),
}
A_MAX = (None, 5.0)
#: Random starts per point by default, and how far below their best Prop may be (fraction).
RANDOM_STARTS = 40
RANDOM_TOLERANCE = 1e-3

def point_changes(axis: str, value, a_max) -> dict:
    """Scenario changes of one table point."""
    changes = {"r_W": value, "r_E": value} if axis == "r_W=r_E" else {axis: value}
    changes["a_max"] = a_max
    return changes


def _winner(plan) -> str:
    return next((s["start"] for s in plan.starts if s["used"]), "")


def run_in_checkout(command: list[str], checkout: Path | None, **kwargs) -> subprocess.CompletedProcess:
    """Run ``command`` (this interpreter) against ``checkout``'s planner, e.g. the previous
    release (None: this one), capturing its output; at most 10 minutes. The command dies with
    this process (a killed benchmark leaves no solve running)."""
    env, cwd = (None, None) if checkout is None else ({**os.environ, "PYTHONPATH": str(checkout)}, checkout)
    return subprocess.run(command, env=env, cwd=cwd, capture_output=True, text=True, timeout=600,
                          preexec_fn=functools.partial(die_with_parent, os.getpid()), **kwargs)


def _baseline(checkout: Path, changes: dict) -> dict:
    """Prop of ``checkout`` at the point, through its command line (``python -m planner solve``,
    the interface every release keeps): φ and the start that won."""
    sets = [arg for key, value in changes.items()
            for arg in ("--set", f"{key}={'none' if value is None else repr(value)}")]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "plan.json"
        run = run_in_checkout([sys.executable, "-m", "planner", "solve", *sets, "-o", str(out)], checkout)
        if run.returncode != 0:
            return {"cse": None, "start": f"failed: {run.stderr.strip().splitlines()[-1:]}"}
        doc = json.loads(out.read_text())
    return {"cse": doc["metrics"]["cse"],
            "start": next((s["start"] for s in doc.get("starts", []) if s.get("used")), "")}


def measure_point(changes: dict, workers: int, baseline: Path | None = None,
                  random_starts: int = RANDOM_STARTS, seed: int = 0) -> dict:
    """Every measurement of one point (see the module docstring); ``random_starts`` = 0 skips
    the random starts."""
    scenario = DEFAULT.replace(**changes)
    t0 = time.perf_counter()
    prop = solve_plan(scenario, "prop", SolveOptions(workers=workers))
    wall = time.perf_counter() - t0
    ben1 = {}
    for alpha in sorted(set(HOLD_ALPHAS) | {SolveOptions.ben1_alpha}):
        try:
            ben1[f"{alpha:g}"] = solve_plan(scenario, "ben1", SolveOptions(ben1_alpha=alpha)).evaluation().cse
        except ValueError:  # the straight line cannot be flown at this α
            ben1[f"{alpha:g}"] = None
    row = {
        "changes": {k: v for k, v in changes.items()},
        "prop": prop.evaluation().cse, "winner": _winner(prop), "wall_s": wall,
        "iterations": prop.solver["iterations"], "ben1": ben1,
    }
    best_ben1 = max((v for v in ben1.values() if v is not None), default=None)
    row["prop_not_below_ben1"] = best_ben1 is None or row["prop"] >= best_ben1 * (1 - 1e-9)
    if random_starts:
        study = run_random_starts(scenario, random_starts, seed, workers)
        row["random"] = study.summary()
        row["prop_minus_random_pct"] = 100 * (row["prop"] / study.best - 1)
        row["prop_not_below_random"] = row["prop"] >= study.best * (1 - RANDOM_TOLERANCE)
    if baseline is not None:
        old = _baseline(baseline, changes)
        row["baseline"], row["baseline_start"] = old["cse"], old["start"]
    return row


def run_quality(workers: int | None = None, baseline: Path | None = None, echo=print,
                results_dir: Path | None = RESULTS, baseline_label: str | None = None,
                random_starts: int = RANDOM_STARTS, seed: int = 0) -> dict:
    """Measure the whole table; writes planner-quality.json and .md into ``results_dir``
    (``baseline_label`` names the ``baseline`` checkout there; default: its path).
    ``random_starts`` per point from ``seed`` (0: none)."""
    workers = workers or available_cores()
    rows, measured = [], {}
    # the T axes first (the acceleration limit's cost over T), each distinct point measured once
    for axis, values in AXES.items():
        for a_max in A_MAX:
            for value in values:
                changes = point_changes(axis, value, a_max)
                key = json.dumps(DEFAULT.replace(**changes).to_dict(), sort_keys=True)
                if key not in measured:
                    measured[key] = measure_point(changes, workers, baseline, random_starts, seed)
                row = {"axis": axis, "value": value, "a_max": a_max, **measured[key]}
                rows.append(row)
                best_random = row["random"]["best"] if "random" in row else None
                echo(f"a_max={a_max} {axis}={value:g}: prop {row['prop']:.3f} ({row['winner']}), "
                     f"best random {_fmt(best_random, 3)}, baseline {row.get('baseline')}, {row['wall_s']:.1f} s")
                results = {"software": software_versions(), "workers": workers,
                           "load_average_at_end": os.getloadavg(), "cpu_count": available_cores(),
                           "baseline_checkout": (baseline_label or str(baseline)) if baseline else None,
                           "random_starts": random_starts, "random_seed": seed, "rows": rows}
                if results_dir is not None:  # after every point: a long run keeps what it measured
                    write_text_atomic(results_dir / "planner-quality.json", json.dumps(results, indent=1) + "\n")
                    write_text_atomic(results_dir / "planner-quality.md", quality_markdown(results))
    if results_dir is not None:
        echo(f"wrote {results_dir / 'planner-quality.md'}")
    return results


def _fmt(value, digits=2) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


#: The random starts' design, in one paragraph (the module docstring of
#: :mod:`benchmarks.random_starts` says it in full).
RANDOM_DESIGN = (
    "*Best random* is the best φ the same AO (Prop's settings, run to convergence) reaches from K "
    "random smooth feasible starts of seed s, and its median and quartiles: phase 1 flies from q_I "
    "over a random bend to a hub drawn on the segment from the midpoint of q_S and q̂_W to q_D, "
    "moved within 30 % of its length; phase 2 flies from the hub onto a circle of log-uniform radius "
    "(the tightest turn at the minimum-power speed to 40 % of |q_D − q_F|) centred within its radius "
    "plus 30 m of q_D, round it 0.25 up to the turns half of T would fly at that speed, in a random "
    "direction, and on to q_F; the polyline is rounded (Chaikin), laid out in N1 and N2 equal steps, "
    "pulled toward the straight line where it is too long for V_max, α is drawn uniformly in the "
    "interval where both phases respect V_max, and the closest trajectory meeting V_max and a_max at "
    "that α is flown at the closed-form powers; draws that break a constraint are discarded "
    "(`benchmarks/random_starts.py`). *Prop − random* is Prop's φ relative to that best.")


def _random_cells(row: dict) -> str:
    """The random-start cells of a row: best (K, seed), quartiles, Prop − best random (%)."""
    study = row.get("random")
    if study is None:
        return "— | — | — |"
    flag = "" if row["prop_not_below_random"] else " **below**"
    return (f"{study['best']:.2f} ({study['starts']}, {study['seed']}) | "
            f"{study['q1']:.2f} / {study['median']:.2f} / {study['q3']:.2f} | "
            f"{row['prop_minus_random_pct']:+.2f} %{flag} |")


def _point_line(r: dict) -> str:
    ben1 = {k: v for k, v in r["ben1"].items() if v is not None}
    best = max(ben1, key=ben1.get) if ben1 else None
    return (f"| {'none' if r['a_max'] is None else _fmt(r['a_max'], 0)} | {r['axis']} = {r['value']:g} | "
            f"{_fmt(r.get('baseline'))} | {_fmt(r['prop'])} | {r['winner']} | "
            f"{_fmt(ben1[best]) if best else '—'} ({best or '—'}) | "
            f"{'yes' if r['prop_not_below_ben1'] else 'NO'} | {_random_cells(r)} "
            f"{r['iterations']} | {r['wall_s']:.1f} |")


def _verdicts(rows: list[dict]) -> str:
    gains = [r["prop"] / r["baseline"] - 1 for r in rows if r.get("baseline")]
    randomized = [r for r in rows if "random" in r]
    text = f"Prop was below the best Ben1 at {sum(not r['prop_not_below_ben1'] for r in rows)} of {len(rows)} points"
    if randomized:
        text += (f", more than {100 * RANDOM_TOLERANCE:g} % below the best random start at "
                 f"{sum(not r['prop_not_below_random'] for r in randomized)} of {len(randomized)}")
    if gains:
        text += (f"; against the previous release it gained {100 * min(gains):+.2f} % to "
                 f"{100 * max(gains):.1f} %")
    return text + "."


def quality_markdown(results: dict) -> str:
    rows = results["rows"]
    lines = ["# Planner quality table", "",
             "Prop's φ (bit/s/J) around the default scenario, one axis at a time, with and without the "
             "acceleration limit. *today* is the previous release solved in the same run "
             f"({results['baseline_checkout'] or 'not measured'}); *new* is Prop as shipped (every start "
             "of its portfolio run to convergence); *best Ben1* is the best Ben1 over the held-start "
             "α grid. "
             f"{results['workers']} worker processes; {results['cpu_count']} cores; the machine was "
             f"shared (load average {results['load_average_at_end'][0]:.1f} at the end), so wall times "
             "are upper bounds (they are Prop's alone). Regenerate: `python -m benchmarks.planner_quality "
             "[--baseline DIR] [--random-starts K] [--random-seed S]`.", "",
             RANDOM_DESIGN, "",
             "| a_max | point | today | new | start that won | best Ben1 (α) | Prop ≥ Ben1 | "
             "best random (K, seed) | random q1 / median / q3 | Prop − random | AO iterations | wall (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    lines += [_point_line(r) for r in rows]
    lines += ["", _verdicts(rows)]
    lines += ["", "## The acceleration limit's cost over T", "",
              "| T (s) | φ, a_max = none | φ, a_max = 5 m/s² | loss |", "|---|---|---|---|"]
    by_t = {}
    for r in rows:
        if r["axis"] == "T":
            by_t.setdefault(r["value"], {})[r["a_max"]] = r["prop"]
    for T, v in sorted(by_t.items()):
        if None in v and 5.0 in v:
            lines.append(f"| {T:g} | {v[None]:.2f} | {v[5.0]:.2f} | {100 * (1 - v[5.0] / v[None]):.1f} % |")
    return "\n".join(lines) + "\n"


def baseline_args(parser: argparse.ArgumentParser) -> None:
    """``--baseline`` and ``--baseline-label``: the previous release measured in the same run."""
    parser.add_argument("--baseline", metavar="DIR", type=Path,
                        help="a checkout of the previous release, run in the same benchmark (alternately "
                             "with this one's solves, or at every point of the quality table)")
    parser.add_argument("--baseline-label", metavar="TEXT",
                        help="how the reports name the --baseline checkout (default: its path)")
    parser.add_argument("--results-dir", default=RESULTS, type=Path, metavar="DIR",
                        help=f"where the results are written (default {RESULTS})")


def checked_outputs(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Refuse (one line, exit 2) a ``--baseline`` that is no checkout of this project and a
    results directory that cannot be written."""
    if args.baseline is not None and not (args.baseline / "planner" / "__init__.py").is_file():
        parser.error(f"--baseline: {args.baseline} is not a checkout of this project")
    try:
        ensure_writable_directory(args.results_dir, "benchmark results")
    except FileError as err:
        parser.error(str(err))


def main(argv: list[str] | None = None) -> int:
    parser = OneLineArgumentParser(prog="python -m benchmarks.planner_quality",
                                   description=__doc__.splitlines()[0])
    baseline_args(parser)
    parser.add_argument("--workers", type=worker_count, metavar="K",
                        help="processes for Prop's starts and the random starts (default: all cores)")
    parser.add_argument("--random-starts", type=positive_int, default=RANDOM_STARTS, metavar="K",
                        help=f"random smooth feasible starts per point (default {RANDOM_STARTS})")
    parser.add_argument("--no-random-starts", action="store_const", const=0, dest="random_starts",
                        help="skip the random-start column")
    parser.add_argument("--random-seed", type=int, default=0, metavar="S",
                        help="seed of the random starts (default 0)")
    args = parser.parse_args(argv)
    checked_outputs(parser, args)
    run_quality(workers=args.workers, baseline=args.baseline, echo=print, results_dir=args.results_dir,
                baseline_label=args.baseline_label, random_starts=args.random_starts, seed=args.random_seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
