"""The points of the paper's figures: the sweeps of Figs. 5-8, the convergence runs of Figs. 2-3,
the default point of Fig. 4, and the solved results keyed by (point name, scheme).

The paper prints no axis values for Figs. 5-8, so the sweep ranges are ours (chosen to span
the paper's default point).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

from verify.planner_sweep import solve_sweep, sweep_specs

SCHEMES = ("prop", "ben1", "ben2")
#: The paper's model has no acceleration limit: reproduce it as published (``--set a_max=5``
#: gives the flyable variant the planner defaults to).
PAPER_OVERRIDES = ("a_max=none",)
#: Fig. 2 and Fig. 3: the flight periods the paper names, s.
CONVERGENCE_T = (50.0, 70.0, 100.0, 120.0)
#: Fig. 4 compares the schemes at the default scenario (T = 100 s, docs/model.md §7).


@dataclass(frozen=True)
class Sweep:
    """One of Figs. 5-8: φ against one scenario quantity."""

    figure: str
    key: str  # scenario key, or "r_j" for r_W = r_E together
    values: tuple[float, ...]
    label: str  # axis label with unit
    log_x: bool = False

    def changes(self, value: float) -> dict[str, float]:
        return {"r_W": value, "r_E": value} if self.key == "r_j" else {self.key: value}


SWEEPS = (
    Sweep("fig05", "eps", (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2), "covertness tolerance ε", True),
    Sweep("fig06", "T", (20.0, 30.0, 40.0, 50.0, 70.0, 100.0, 120.0, 150.0, 200.0, 250.0, 300.0),
          "flight period T (s)"),
    Sweep("fig07", "P_J_max", (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0), "jamming power bound P̂ (W)", True),
    Sweep("fig08", "r_j", (0.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 50.0),
          "estimation error radius r_j = r_W = r_E (m)"),
)


def _point_key(changes: dict[str, float]) -> str:
    return ",".join(f"{k}={changes[k]:g}" for k in sorted(changes))


def point_name(changes: dict[str, float], base: dict[str, Any]) -> str:
    """Canonical name of a scenario change; values equal to the base scenario's are dropped, so a
    sweep value at the default is the default point (solved once)."""
    return _point_key({k: v for k, v in changes.items() if base.get(k) != v})


def paper_points(base: dict[str, Any], sweeps: Sequence[Sweep] = SWEEPS,
                 convergence_T: Sequence[float] = CONVERGENCE_T) -> dict[str, dict[str, float]]:
    """Every distinct scenario change the figures need, keyed by a canonical name."""
    points: dict[str, dict[str, float]] = {}

    def add(changes):
        effective = {k: float(v) for k, v in changes.items() if base.get(k) != v}
        points.setdefault(_point_key(effective), effective)

    for T in convergence_T:
        add({"T": T})
    add({})
    for sweep in sweeps:
        for value in sweep.values:
            add(sweep.changes(value))
    return points


def rec_point(rec: dict) -> str:
    """The point name of a run record."""
    return rec["point"]["point"]


def solve_points(base: dict[str, Any], points: dict[str, dict[str, float]], workers: int | None, executor: str,
                 scheduler: str | None, progress: bool) -> tuple[list[dict], dict[tuple[str, str], dict]]:
    """One planner-only campaign run per point and scheme, solved through the campaign executor:
    the runs, and their records keyed by (point name, scheme)."""
    specs = sweep_specs("paper", base, [({"point": name, **changes}, changes) for name, changes in points.items()],
                        SCHEMES)
    records = solve_sweep(specs, "paper", workers, executor, scheduler, progress)
    return specs, {(rec_point(rec), rec["scheme"]): rec for rec in records}


class Results:
    """Solved records keyed by (point name, scheme), looked up by scenario change."""

    def __init__(self, records: dict[tuple[str, str], dict], base: dict[str, Any]):
        self.records = records
        self.base = base

    def done(self, changes: dict[str, float], scheme: str) -> dict | None:
        """The record of a finished solve at ``changes``, or None (missing or failed)."""
        rec = self.get(changes, scheme)
        return rec if rec is not None and rec["status"] == "done" else None

    def get(self, changes: dict[str, float], scheme: str) -> dict | None:
        """The record at ``changes`` whatever its status, or None."""
        return self.records.get((point_name(changes, self.base), scheme))

    def series(self, sweep: Sweep, scheme: str,
               metric: Callable[[dict], float] = lambda rec: rec["metrics"]["cse"]
               ) -> tuple[list[float], list[float], list[str]]:
        """(x, metric, missing x) along a sweep; φ by default."""
        xs, ys, missing = [], [], []
        for value in sweep.values:
            rec = self.done(sweep.changes(value), scheme)
            if rec is None:
                missing.append(f"{value:g}")
                continue
            xs.append(value)
            ys.append(metric(rec))
        return xs, ys, missing
