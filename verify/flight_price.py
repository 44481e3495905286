"""The price of flight-readiness: φ against the relay position error r_R and against the wind.

``python -m verify flight-price -o reports/flight`` solves Prop, Ben1 and Ben2 at the default
scenario (planner only, the campaign's executor and run function) for r_R in
:data:`RELAY_ERRORS` (still air) and for a wind of each speed in :data:`WIND_SPEEDS` blowing
against the transit q_I -> q_F (head) and across it (cross), r_R = 0 (docs/model.md §13, §14).
It writes ``flight.png`` (both panels), ``data/flight.csv``, ``flight.json`` and a ``README.md``.

Theory says φ cannot rise with r_R: every bound of a design weakens as r_R grows and its energy
does not change, so the best plan at a larger r_R is feasible, and no better, at a smaller one.
It says nothing of the kind for the wind: a wind can lower the power a plan needs (the relay
then meets a more economical air speed), so the wind curves are reported as they come, each
beside the still-air plan evaluated in that wind (what ignoring the wind costs).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from planner.design import Design, evaluate
from planner.solvers.options import SCHEMES
from planner.scenario import ScenarioError, build_scenario, scenario_from_mapping
from verify import plan_figures
from verify.campaign.model import CampaignError
from verify.planner_sweep import readme_head, solve_sweep, sweep_specs, write_sweep_report

#: Relay position errors r_R of the left panel, m (still air).
RELAY_ERRORS = (0.0, 1.0, 2.0, 5.0, 10.0)
#: Wind speeds of the right panel, m/s (r_R = 0).
WIND_SPEEDS = (0.0, 3.0, 6.0, 9.0)
#: Wind directions relative to the transit q_I -> q_F: against it, and across it (to its left).
WIND_DIRECTIONS = ("head", "cross")


def wind_vector(scenario, direction: str, speed: float) -> tuple[float, float]:
    """The plan-frame wind (m/s) of ``speed`` blowing against (head) or across (cross) q_I -> q_F."""
    u = np.subtract(scenario.q_F, scenario.q_I)
    u = u / np.linalg.norm(u)
    vector = -u if direction == "head" else np.array([-u[1], u[0]])
    return float(speed * vector[0]) + 0.0, float(speed * vector[1]) + 0.0


def flight_points(scenario, relay_errors: Sequence[float] = RELAY_ERRORS,
                  wind_speeds: Sequence[float] = WIND_SPEEDS) -> list[tuple[dict, dict]]:
    """(point, scenario changes) of every solve: the r_R axis, then each wind direction's speeds > 0
    (the still-air r_R = 0 point serves both axes)."""
    points = [({"axis": "r_R", "value": float(r)}, {"r_R": float(r)}) for r in relay_errors]
    for direction in WIND_DIRECTIONS:
        for speed in wind_speeds:
            if speed > 0:
                points.append(({"axis": direction, "value": float(speed)},
                               {"wind": list(wind_vector(scenario, direction, speed))}))
    return points


def _row(rec: dict) -> dict:
    m = rec.get("metrics") or {}
    return {"scheme": rec["scheme"], "axis": rec["point"]["axis"], "value": rec["point"]["value"],
            "status": rec["status"], "cse": m.get("cse"), "rate_avg": m.get("rate_avg"),
            "energy_exact": m.get("energy_exact"), "alpha": m.get("alpha"), "error": rec.get("error"),
            "still_air_plan_cse": None}


def _still_air_in_wind(rows: list[dict], records: list[dict]) -> None:
    """Fill each wind row's ``still_air_plan_cse``: the still-air plan of its scheme evaluated in
    that row's wind (its trajectory, powers and α kept; the energy at the air speed)."""
    still = {r["scheme"]: r for r in records
             if r["status"] == "done" and r["point"]["axis"] == "r_R" and r["point"]["value"] == 0.0}
    for row, rec in zip(rows, records):
        base = still.get(row["scheme"])
        if row["axis"] == "r_R" or base is None or rec["status"] != "done":
            continue
        doc = base["plan"]
        design = Design(alpha=doc["alpha"], waypoints=doc["waypoints"], P_S=doc["P_S"], P_R=doc["P_R"])
        row["still_air_plan_cse"] = evaluate(scenario_from_mapping(rec["scenario"], ""), design).cse


def _monotone_in_relay_error(rows: list[dict], xi: float) -> dict[str, list[float]]:
    """Per scheme, the rises of φ along r_R by more than ξ̂ (theory: none)."""
    out = {}
    for scheme in dict.fromkeys(r["scheme"] for r in rows):
        curve = [r["cse"] for r in sorted((r for r in rows if r["scheme"] == scheme and r["axis"] == "r_R"
                                           and r["cse"] is not None), key=lambda r: r["value"])]
        out[scheme] = [curve[i] - curve[i - 1] for i in range(1, len(curve)) if curve[i] > curve[i - 1] + xi]
    return out


def flight_figure(rows: list[dict]):
    """φ against r_R (left) and against the wind speed (right, head solid, cross dashed)."""
    fig, (ax_r, ax_w) = plan_figures.new_figure(10.0, 4.2, ncols=2)
    still = {r["scheme"]: r["cse"] for r in rows if r["axis"] == "r_R" and r["value"] == 0.0}
    for scheme in SCHEMES:
        color, label = plan_figures.SCHEME_COLORS[scheme], plan_figures.SCHEME_LABELS[scheme]
        curve = sorted((r["value"], r["cse"]) for r in rows
                       if r["scheme"] == scheme and r["axis"] == "r_R" and r["cse"] is not None)
        if curve:
            ax_r.plot(*zip(*curve), color=color, marker="o", label=label)
        for direction, style in zip(WIND_DIRECTIONS, ("-", "--")):
            curve = sorted([(0.0, still[scheme])] if still.get(scheme) is not None else [])
            curve += sorted((r["value"], r["cse"]) for r in rows
                            if r["scheme"] == scheme and r["axis"] == direction and r["cse"] is not None)
            if curve:
                ax_w.plot(*zip(*curve), color=color, marker="o", linestyle=style, label=f"{label}, {direction}")
    ax_r.set_xlabel("relay position error r_R (m)")
    ax_r.set_title("still air: every bound at the worst point of the relay's disk")
    ax_w.set_xlabel("wind speed (m/s), against (head) or across (cross) q_I → q_F")
    ax_w.set_title("r_R = 0: power at the air speed |v − w|")
    for ax in (ax_r, ax_w):
        ax.set_ylabel("φ (bit/s/J)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    return fig


#: Columns of ``data/flight.csv``.
CSV_COLUMNS = ("scheme", "axis", "value", "status", "cse", "rate_avg", "energy_exact", "alpha",
               "still_air_plan_cse")


def _pct(value: float | None, ref: float | None) -> str:
    return "—" if value is None or not ref else f"{100 * (value / ref - 1):+.2f} %"


def _readme(summary: dict) -> str:
    rows = summary["rows"]
    still = {r["scheme"]: r["cse"] for r in rows if r["axis"] == "r_R" and r["value"] == 0.0}
    lines = [*readme_head(summary, "The price of flight-readiness",
                          " (docs/model.md §13 for r_R, §14 for the wind).",
                          ("φ against r_R and against the wind speed", "flight.png")),
             "A relay that may be anywhere within r_R of its waypoint gets every bound at the worst point of "
             "that disk, so φ cannot rise with r_R (a plan for a larger r_R is feasible for a smaller one). "
             f"Rises by more than the AO tolerance ξ̂ = {summary['xi']:g} bit/s/J would mean a worse local "
             "optimum at the smaller r_R:", ""]
    for scheme, rises in summary["relay_error_rises"].items():
        verdict = "never rises" if not rises else f"rises at {len(rises)} step(s), by up to {max(rises):.4f} bit/s/J"
        lines.append(f"- {plan_figures.SCHEME_LABELS[scheme]}, φ as r_R grows: {verdict}")
    lines += ["", "The wind has no such order: the power follows the air speed, and a wind can make the same "
              "ground path cheaper to fly. *Still-air plan* is the r_R = 0, still-air plan of the scheme "
              "evaluated in that wind (its trajectory, powers and α kept): the gap to the wind-aware plan is "
              "what ignoring the wind costs.", "",
              "| scheme | axis | value | φ (bit/s/J) | φ vs still air, r_R = 0 | still-air plan in this wind |"
              " wind-aware gain |",
              "|---|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        cse = f"{r['cse']:.4f}" if r["cse"] is not None else f"failed: {r['error']}"
        unit = "m" if r["axis"] == "r_R" else "m/s"
        aware = r["still_air_plan_cse"]
        lines.append(f"| {plan_figures.SCHEME_LABELS[r['scheme']]} | {r['axis']} | {r['value']:g} {unit} | {cse} | "
                     f"{_pct(r['cse'], still.get(r['scheme']))} | "
                     f"{'—' if aware is None else f'{aware:.4f}'} | {_pct(r['cse'], aware)} |")
    return "\n".join(lines) + "\n"


def price_of_flight_readiness(output: Path, workers: int | None = None, executor: str = "local",
                              scheduler: str | None = None, overrides: Sequence[str] = (),
                              progress: bool = True, echo: Callable[[str], None] = print,
                              relay_errors: Sequence[float] = RELAY_ERRORS,
                              wind_speeds: Sequence[float] = WIND_SPEEDS, schemes: Sequence[str] = SCHEMES,
                              command_line: str | None = None) -> dict[str, Any]:
    """Solve every point, write the figure, its data and a README into ``output``; returns the summary."""
    from verify.provenance import git_commit, machine, package_versions

    source = git_commit()  # before anything is written: the outputs would count as local changes

    try:
        base_scenario = build_scenario(None, overrides)
    except ScenarioError as err:
        raise CampaignError(str(err)) from None
    base = base_scenario.to_dict()
    specs = sweep_specs("flight", base, flight_points(base_scenario, relay_errors, wind_speeds), schemes)
    echo(f"flight: {len(specs)} solves")
    t0 = time.perf_counter()
    records = solve_sweep(specs, "flight", workers, executor, scheduler, progress)
    wall = time.perf_counter() - t0
    order = {"r_R": 0, **{d: i + 1 for i, d in enumerate(WIND_DIRECTIONS)}}
    records.sort(key=lambda r: (SCHEMES.index(r["scheme"]), order[r["point"]["axis"]], r["point"]["value"]))
    rows = [_row(r) for r in records]
    _still_air_in_wind(rows, records)
    summary = {
        "format": "covert-relay-flight-price", "version": "1.0",
        "command_line": command_line or "python -m verify flight-price -o reports/flight",
        "overrides": list(overrides), "xi": base["xi"], "relay_errors": list(relay_errors),
        "wind_speeds": list(wind_speeds), "wind_directions": {d: list(wind_vector(base_scenario, d, 1.0))
                                                               for d in WIND_DIRECTIONS},
        "solves": len(specs), "wall_s": wall, "rows": rows,
        "relay_error_rises": _monotone_in_relay_error(rows, base["xi"]),
        "failures": [r for r in rows if r["status"] != "done"],
        "versions": package_versions(), "git": source, "machine": machine(),
    }
    write_sweep_report(output, "flight", flight_figure(rows), rows, CSV_COLUMNS, summary, _readme(summary))
    return summary
