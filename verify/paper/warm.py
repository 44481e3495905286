"""Warm starts along the relaxation sweeps: the neighbouring point's plan as an extra start.

Along ε (larger is looser) and r_j (smaller is looser) a plan of the tighter neighbour is
feasible at the looser point, so the looser point's φ can never honestly be below it. The sweep
points are solved independently (in parallel); this pass walks each such sweep from tight to
loose and re-solves, with the neighbour's design added to the planner's starts, every point
whose φ came out below its tighter neighbour's. The re-solve replaces the record only if it is
better; the record says which point's plan warmed it.
"""

from __future__ import annotations

from typing import Callable, Sequence

from verify.paper.claims import RELAXATIONS
from verify.paper.sweeps import Results, Sweep, point_name
from verify.runs.point import run_point

#: Schemes whose solve takes a warm start (Ben2's straight line admits no other trajectory).
WARM_SCHEMES = ("prop", "ben1")


def warm_start_sweeps(records: dict[tuple[str, str], dict], specs: Sequence[dict], base: dict,
                      sweeps: Sequence[Sweep], echo: Callable[[str], None] = print) -> int:
    """Re-solve points below their tighter neighbour with its plan as a start; returns how many
    records improved. ``records`` is updated in place."""
    by_key = {(spec["point"]["point"], spec["scheme"]): spec for spec in specs}
    results = Results(records, base)
    improved = 0
    for sweep in sweeps:
        if sweep.key not in RELAXATIONS:
            continue
        direction, _ = RELAXATIONS[sweep.key]
        values = sorted(sweep.values, reverse=direction == "non-increasing")  # tight -> loose
        for scheme in WARM_SCHEMES:
            previous = None
            for value in values:
                changes = sweep.changes(value)
                rec = results.done(changes, scheme)
                if rec is None:
                    previous = None
                    continue
                if previous is not None and rec["metrics"]["cse"] < previous["metrics"]["cse"]:
                    key = (point_name(changes, base), scheme)
                    design = {k: previous["plan"][k] for k in ("alpha", "waypoints", "P_S", "P_R")}
                    spec = {**by_key[key], "warm_start": design}
                    again = run_point(spec)
                    if again["status"] == "done" and again["metrics"]["cse"] > rec["metrics"]["cse"]:
                        again["warm_start_from"] = previous["point"]["point"] or "default"
                        echo(f"paper: {scheme} at {key[0]} warmed by {again['warm_start_from']}: "
                             f"φ {rec['metrics']['cse']:.4g} -> {again['metrics']['cse']:.4g}")
                        records[key] = rec = again
                        improved += 1
                previous = rec
    return improved
