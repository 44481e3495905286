"""The price of certainty: φ against the certification margin and against the outage level δ.

``python -m verify certainty -o reports/certainty`` solves Prop, Ben1 and Ben2 at the default
scenario (planner only, the same executor and run function as a campaign) for a grid of
``covert_margin`` values (mean criterion) and for the outage criterion at δ in
:data:`OUTAGE_LEVELS`, and writes ``certainty.png`` (both panels), the data behind it
(``data/certainty.csv``), ``certainty.json`` and a ``README.md``. The margin ``--certify``
picks for a 10^6-trial check at 0.99 confidence is marked on the margin panel.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable, Sequence

from foundation.stats import DEFAULT_CONFIDENCE
from planner.solvers.options import SCHEMES
from planner.scenario import ScenarioError, build_scenario
from verify import plan_figures
from verify.campaign.model import CampaignError
from verify.planner_sweep import readme_head, solve_sweep, sweep_specs, write_sweep_report

#: Certification margins m of the left panel (mean criterion).
MARGINS = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5)
#: Outage levels δ of the right panel (outage criterion, no margin).
OUTAGE_LEVELS = (0.5, 0.2, 0.1, 0.05, 0.01)
#: The check the marked --certify margin is chosen for: trials per slot, confidence.
CERTIFY_CHECK = (1_000_000, DEFAULT_CONFIDENCE)


def certainty_points(margins: Sequence[float] = MARGINS,
                     outage_levels: Sequence[float] = OUTAGE_LEVELS) -> list[dict[str, Any]]:
    """The scenario changes of every point: the margin grid, then the outage levels."""
    points: list[dict[str, Any]] = [{"covert_margin": float(m)} for m in margins]
    points += [{"covert_criterion": "outage", "outage_max": float(d)} for d in outage_levels]
    return points


def certainty_figure(rows: list[dict], certified_margin: float | None,
                     outage_levels: Sequence[float] = OUTAGE_LEVELS):
    """φ against the margin (left) and against δ (right, log axis) per scheme."""
    fig, (ax_m, ax_d) = plan_figures.new_figure(10.0, 4.2, ncols=2)
    for scheme in SCHEMES:
        style = {"color": plan_figures.SCHEME_COLORS[scheme], "marker": "o",
                 "label": plan_figures.SCHEME_LABELS[scheme]}
        for ax, criterion, key in ((ax_m, "mean", "covert_margin"), (ax_d, "outage", "outage_max")):
            curve = sorted((r[key], r["cse"]) for r in rows
                           if r["scheme"] == scheme and r["criterion"] == criterion and r["cse"] is not None)
            if curve:
                ax.plot(*zip(*curve), **style)
    if certified_margin is not None:
        n, c = CERTIFY_CHECK
        ax_m.axvline(certified_margin, color="gray", linestyle="--", linewidth=1.0,
                     label=f"--certify {n:.0e},{c:g}: m = {certified_margin:.3f}")
    ax_m.set_xlabel("certification margin m (designed against ε(1 - m))")
    ax_m.set_ylabel("φ (bit/s/J)")
    ax_m.set_title("mean criterion: DEP ≥ 1 - ε(1 - m)")
    ax_d.set_xscale("log")
    ax_d.set_xticks(list(outage_levels), [f"{d:g}" for d in outage_levels])
    ax_d.minorticks_off()
    ax_d.invert_xaxis()
    ax_d.set_xlabel("outage level δ (log scale; stricter to the right)")
    ax_d.set_ylabel("φ (bit/s/J)")
    ax_d.set_title("outage criterion: P(DEP_block < 1 - ε) ≤ δ")
    for ax in (ax_m, ax_d):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    return fig


def _row(rec: dict) -> dict:
    sc = rec.get("scenario") or {}
    m = rec.get("metrics") or {}
    return {"scheme": rec["scheme"], "criterion": sc.get("covert_criterion", rec["point"].get("covert_criterion", "mean")),
            "covert_margin": sc.get("covert_margin", rec["point"].get("covert_margin", 0.0)),
            "outage_max": sc.get("outage_max", rec["point"].get("outage_max")),
            "status": rec["status"], "cse": m.get("cse"), "rate_avg": m.get("rate_avg"),
            "energy": m.get("energy"), "alpha": m.get("alpha"), "error": rec.get("error")}


#: Columns of ``data/certainty.csv``.
CSV_COLUMNS = ("scheme", "criterion", "covert_margin", "outage_max", "status", "cse", "rate_avg", "energy", "alpha")


def _readme(summary: dict) -> str:
    rows = summary["rows"]
    base = {r["scheme"]: r["cse"] for r in rows if r["criterion"] == "mean" and r["covert_margin"] == 0.0}
    lines = [*readme_head(summary, "The price of certainty",
                          f"; every plan claims DEP ≥ 1 − ε = {1 - summary['eps']:g}.",
                          ("φ against the margin and against δ", "certainty.png")),
             f"`--certify {CERTIFY_CHECK[0]},{CERTIFY_CHECK[1]}` picks m = {summary['certified_margin']:.4f} "
             "for this scenario (the dashed line)."]
    lines += ["", "Certainty can only cost φ: a plan designed for a larger margin or a smaller δ is feasible "
              "for every weaker requirement. Where φ rises along a curve (by more than the AO tolerance "
              f"ξ̂ = {summary['xi']:g} bit/s/J) the solver ended in a worse local optimum at the weaker point:", ""]
    for scheme in dict.fromkeys(r["scheme"] for r in rows):
        for criterion, key, label in (("mean", "covert_margin", "m"), ("outage", "outage_max", "δ")):
            curve = [r["cse"] for r in sorted((r for r in rows if r["scheme"] == scheme and r["criterion"] == criterion
                                               and r["cse"] is not None),
                                              key=lambda r: r[key] if criterion == "mean" else -r[key])]
            rises = [i for i in range(1, len(curve)) if curve[i] > curve[i - 1] + summary["xi"]]
            verdict = ("never rises" if not rises else
                       f"rises at {len(rises)} of {len(curve) - 1} steps (largest +"
                       f"{100 * max(curve[i] / curve[i - 1] - 1 for i in rises):.2f} %)")
            if len(curve) > 1:
                lines.append(f"- {plan_figures.SCHEME_LABELS[scheme]}, φ as {label} tightens: {verdict}")
    lines += ["", "| scheme | criterion | m | δ | φ (bit/s/J) | φ vs m = 0 |", "|---|---|---:|---:|---:|---:|"]
    for r in rows:
        rel = (f"{100 * (r['cse'] / base[r['scheme']] - 1):+.2f} %"
               if r["cse"] is not None and base.get(r["scheme"]) else "—")
        cse = f"{r['cse']:.4f}" if r["cse"] is not None else f"failed: {r['error']}"
        delta = "—" if r["outage_max"] is None else f"{r['outage_max']:g}"
        lines.append(f"| {plan_figures.SCHEME_LABELS[r['scheme']]} | {r['criterion']} | {r['covert_margin']:g} | "
                     f"{delta} | {cse} | {rel} |")
    return "\n".join(lines) + "\n"


def price_of_certainty(output: Path, workers: int | None = None, executor: str = "local",
                       scheduler: str | None = None, overrides: Sequence[str] = (), progress: bool = True,
                       echo: Callable[[str], None] = print, margins: Sequence[float] = MARGINS,
                       outage_levels: Sequence[float] = OUTAGE_LEVELS, schemes: Sequence[str] = SCHEMES,
                       command_line: str | None = None) -> dict:
    """Solve every point, write the figure, its data and a README into ``output``; returns the summary."""
    from planner.certify import certification_margin
    from verify.provenance import git_commit, machine, package_versions

    source = git_commit()  # before anything is written: the outputs would count as local changes

    try:
        base_scenario = build_scenario(None, overrides)
        certified, _ = certification_margin(base_scenario, *CERTIFY_CHECK)
    except ScenarioError as err:
        raise CampaignError(str(err)) from None
    base = base_scenario.to_dict()
    specs = sweep_specs("certainty", base, [(c, c) for c in certainty_points(margins, outage_levels)], schemes)
    echo(f"certainty: {len(specs)} solves")
    t0 = time.perf_counter()
    records = solve_sweep(specs, "certainty", workers, executor, scheduler, progress)
    wall = time.perf_counter() - t0
    rows = sorted((_row(r) for r in records),
                  key=lambda r: (SCHEMES.index(r["scheme"]), r["criterion"], r["covert_margin"],
                                 -(r["outage_max"] or 0.0)))
    summary = {
        "format": "covert-relay-certainty", "version": "1.0",
        "command_line": command_line or "python -m verify certainty -o reports/certainty",
        "overrides": list(overrides), "eps": base["eps"], "xi": base["xi"], "margins": list(margins),
        "outage_levels": list(outage_levels), "certify_check": list(CERTIFY_CHECK),
        "certified_margin": certified, "solves": len(specs), "wall_s": wall, "rows": rows,
        "failures": [r for r in rows if r["status"] != "done"],
        "versions": package_versions(), "git": source, "machine": machine(),
    }
    write_sweep_report(output, "certainty", certainty_figure(rows, certified, outage_levels), rows, CSV_COLUMNS,
                       summary, _readme(summary))
    return summary
