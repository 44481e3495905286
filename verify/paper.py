"""The paper's Figs. 2-8 regenerated with Prop, Ben1 and Ben2, and its qualitative claims tested.

``python -m verify paper [-o reports/paper]`` solves every point of the paper's figures (through
the same executor and run function as a campaign, planner only), then writes one PNG per figure,
the data behind each (CSV, plus ``paper.json`` with every solve), ``claims.json`` and a
``README.md`` with the figures and the claims table. The paper prints no axis values for
Figs. 5-8, so the sweep ranges below are ours (chosen to span the paper's default point).

Each claim is tested by a small function of the solved data that says *reproduced* or *not
reproduced* and gives the numbers it looked at; tolerances are stated in the claim's
``criterion``. A claim the model cannot express (Fig. 6's "two observation frequencies of W",
MODEL.md §8.7) is listed as *not reproducible as stated*.
"""

from __future__ import annotations

import csv
import io
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from planner.model import average_rate_lower_bound
from planner.scenario import ScenarioError, build_scenario
from verify import figures
from verify.campaign import PlannerSettings, RunSpec, config_hash
from planner.io import write_json_atomic, write_text_atomic

SCHEMES = ("prop", "ben1", "ben2")
#: The paper's model has no acceleration limit: reproduce it as published (``--set a_max=5``
#: gives the flyable variant the planner defaults to).
PAPER_OVERRIDES = ("a_max=none",)
#: Fig. 2 and Fig. 3: the flight periods the paper names, s.
CONVERGENCE_T = (50.0, 70.0, 100.0, 120.0)
#: Fig. 4 compares the schemes at the default scenario (T = 100 s, MODEL.md §7).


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

#: Relative tolerance below which a change in φ counts as flat (solver accuracy, local optima).
FLAT_RTOL = 1e-3
#: Relative change that counts as a real rise or fall.
TREND_RTOL = 1e-2


# ------------------------------------------------------------------------------ the points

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


def _specs(base: dict[str, Any], points: dict[str, dict[str, float]]) -> list[dict]:
    planner = PlannerSettings().as_dict()
    specs = []
    for name, changes in points.items():
        for scheme in SCHEMES:
            scenario = {**base, **changes}
            run_id = config_hash({"paper": True, "scenario": scenario, "scheme": scheme, "planner": planner})
            specs.append(RunSpec(run_id=run_id, index=len(specs), point={"point": name, **changes},
                                 scenario=scenario, scheme=scheme, seed=0, planner=planner).as_dict())
    return specs


# ------------------------------------------------------------------------------ claims

def _rel(a: float, b: float) -> float:
    return (a - b) / max(abs(b), 1e-300)


def largest_drop(y: Sequence[float]) -> tuple[float, int]:
    """Largest relative decrease between neighbours, and where (index of the lower point)."""
    worst, where = 0.0, -1
    for i in range(1, len(y)):
        drop = -_rel(y[i], y[i - 1])
        if drop > worst:
            worst, where = drop, i
    return worst, where


def rises(y: Sequence[float]) -> tuple[bool, str]:
    """φ rises overall (last >= first by TREND_RTOL) and never drops by more than FLAT_RTOL."""
    gain = _rel(y[-1], y[0])
    drop, at = largest_drop(y)
    ok = gain >= TREND_RTOL and drop <= FLAT_RTOL
    text = f"overall change {gain:+.2%}, largest drop between neighbours {drop:.2%}"
    return ok, text + (f" (at point {at + 1})" if drop > FLAT_RTOL else "")


def falls(y: Sequence[float]) -> tuple[bool, str]:
    ok, text = rises([-v for v in y])
    gain = _rel(y[-1], y[0])
    rise, at = largest_drop([-v for v in y])
    text = f"overall change {gain:+.2%}, largest rise between neighbours {rise:.2%}"
    return ok, text + (f" (at point {at + 1})" if rise > FLAT_RTOL else "")


def rises_then_levels(x: Sequence[float], y: Sequence[float]) -> tuple[bool, str]:
    """Rising (as :func:`rises`), and the rise over the upper half of the sweep smaller than over the lower half."""
    ok, text = rises(y)
    mid = len(y) // 2
    lower, upper = _rel(y[mid], y[0]), _rel(y[-1], y[mid])
    levels = upper < lower
    return ok and levels, (f"{text}; rise over x <= {x[mid]:g}: {lower:+.2%}, over x >= {x[mid]:g}: {upper:+.2%}")


def rises_then_falls(x: Sequence[float], y: Sequence[float]) -> tuple[bool, str]:
    """The maximum is interior, with a rise of TREND_RTOL before it and a fall of TREND_RTOL after it."""
    k = int(np.argmax(y))
    rise, fall = _rel(y[k], y[0]), _rel(y[k], y[-1])
    ok = 0 < k < len(y) - 1 and rise >= TREND_RTOL and fall >= TREND_RTOL
    return ok, (f"maximum φ = {y[k]:.4g} at {x[k]:g}; rise from the first point {rise:+.2%}, "
                f"above the last point by {fall:+.2%}")


def _series(results: dict, sweep: Sweep, scheme: str, base: dict) -> tuple[list[float], list[float], list[str]]:
    xs, ys, missing = [], [], []
    for value in sweep.values:
        rec = results.get((point_name(sweep.changes(value), base), scheme))
        if rec is None or rec["status"] != "done":
            missing.append(f"{value:g}")
            continue
        xs.append(value)
        ys.append(rec["metrics"]["cse"])
    return xs, ys, missing


def _claim(cid: str, figure: str, claim: str, criterion: str, ok: bool | None, numbers: str) -> dict:
    status = "not evaluated" if ok is None else ("reproduced" if ok else "not reproduced")
    return {"id": cid, "figure": figure, "claim": claim, "criterion": criterion, "status": status,
            "numbers": numbers}


def evaluate_claims(results: dict, base: dict, sweeps: Sequence[Sweep] = SWEEPS,
                    convergence_T: Sequence[float] = CONVERGENCE_T, max_iterations: int = 10) -> list[dict]:
    """The paper's qualitative claims tested on solved results keyed by (point name, scheme)."""
    claims: list[dict] = []
    by_fig = {s.figure: s for s in sweeps}

    # Fig. 2: convergence
    iters, near = {}, {}
    for T in convergence_T:
        for scheme in SCHEMES:
            rec = results.get((point_name({"T": T}, base), scheme))
            if rec is None or rec["status"] != "done":
                continue
            trace = [row["cse"] for row in rec["plan"]["trace"]]
            iters[(T, scheme)] = len(trace) - 1
            final = trace[-1]
            near[(T, scheme)] = next(i for i, v in enumerate(trace) if v >= final - 0.01 * abs(final))
    if iters:
        worst = max(iters, key=iters.get)
        listing = ", ".join(f"{SCHEMES_LABEL[s]} T={T:g}: {n}" for (T, s), n in sorted(iters.items()))
        claims.append(_claim(
            "convergence-stop", "fig02", "Algorithm 2 converges within about 10 iterations",
            f"the AO stopping rule (gain in φ <= ξ̂ = {base.get('xi', 0.01):g}) is met within {max_iterations} "
            f"iterations for every T in {{{', '.join(f'{t:g}' for t in convergence_T)}}} and scheme",
            max(iters.values()) <= max_iterations,
            f"iterations to the stopping rule: {listing}; most: {iters[worst]} ({SCHEMES_LABEL[worst[1]]}, "
            f"T = {worst[0]:g} s)"))
        worst = max(near, key=near.get)
        claims.append(_claim(
            "convergence-1pct", "fig02", "φ plateaus within about 10 iterations",
            f"φ is within 1% of its final value within {max_iterations} iterations for every T and scheme",
            max(near.values()) <= max_iterations,
            f"iterations to within 1%: most {near[worst]} ({SCHEMES_LABEL[worst[1]]}, T = {worst[0]:g} s); "
            + ", ".join(f"{SCHEMES_LABEL[s]} T={T:g}: {n}" for (T, s), n in sorted(near.items()))))
    else:
        claims.append(_claim("convergence-stop", "fig02", "Algorithm 2 converges within about 10 iterations",
                             "", None, "no convergence run finished"))

    # Prop above Ben1 and Ben2 at every point
    gaps = []
    names = {name for name, _ in results}
    for name in sorted(names):
        recs = {s: results.get((name, s)) for s in SCHEMES}
        if all(r is not None and r["status"] == "done" for r in recs.values()):
            phi = {s: r["metrics"]["cse"] for s, r in recs.items()}
            gaps.append((_rel(phi["prop"], max(phi["ben1"], phi["ben2"])), name or "default", phi))
    if gaps:
        g, where, phi = min(gaps)
        claims.append(_claim(
            "prop-best", "fig02, fig05-fig08", "Prop is above Ben1 and Ben2 at every point",
            "φ_Prop > max(φ_Ben1, φ_Ben2) at every solved point of Figs. 2-8",
            all(gap > 0 for gap, _, _ in gaps),
            f"{sum(gap > 0 for gap, _, _ in gaps)} of {len(gaps)} points; smallest margin {g:+.2%} at "
            f"{where} (Prop {phi['prop']:.4g}, Ben1 {phi['ben1']:.4g}, Ben2 {phi['ben2']:.4g} bit/s/J)"))

    def per_scheme(cid, figure, claim, criterion, test):
        sweep = by_fig.get(figure)
        if sweep is None:
            return
        for scheme in SCHEMES:
            xs, ys, missing = _series(results, sweep, scheme, base)
            if len(ys) < 3:
                claims.append(_claim(f"{cid}-{scheme}", figure, f"{claim} ({SCHEMES_LABEL[scheme]})", criterion,
                                     None, f"only {len(ys)} points solved"))
                continue
            ok, text = test(xs, ys)
            values = ", ".join(f"{x:g}: {y:.4g}" for x, y in zip(xs, ys))
            miss = f"; failed points: {', '.join(missing)}" if missing else ""
            claims.append(_claim(f"{cid}-{scheme}", figure, f"{claim} ({SCHEMES_LABEL[scheme]})", criterion, ok,
                                 f"{text}. φ (bit/s/J) by {sweep.key}: {values}{miss}"))

    per_scheme("eps-rise-level", "fig05", "φ rises with ε, then levels off",
               f"rises: last point >= first by {TREND_RTOL:.0%} and no drop > {FLAT_RTOL:.1%} between "
               f"neighbours; levels: the rise over the upper half of the ε range is smaller than over the lower half",
               rises_then_levels)
    per_scheme("T-rise-fall", "fig06", "φ rises, then falls with T",
               f"the maximum over T is interior, >= {TREND_RTOL:.0%} above the first and the last point",
               rises_then_falls)

    # α falls as T grows (Fig. 3, Prop)
    alphas = []
    for T in convergence_T:
        rec = results.get((point_name({"T": T}, base), "prop"))
        if rec is not None and rec["status"] == "done":
            alphas.append((T, rec["metrics"]["alpha"]))
    if len(alphas) >= 2:
        ys = [a for _, a in alphas]
        ok = all(b < a for a, b in zip(ys, ys[1:]))
        extra = ""
        sweep = by_fig.get("fig06")
        if sweep is not None:
            grid = []
            for T in sweep.values:
                rec = results.get((point_name(sweep.changes(T), base), "prop"))
                if rec is not None and rec["status"] == "done":
                    grid.append(f"{T:g}: {rec['metrics']['alpha']:.4f}")
            extra = f"; on the Fig. 6 grid: {', '.join(grid)}"
        claims.append(_claim(
            "alpha-falls-T", "fig03", "The optimal α falls as T grows (Prop)",
            f"α strictly decreasing over T in {{{', '.join(f'{t:g}' for t in convergence_T)}}} s",
            ok, "α by T: " + ", ".join(f"{T:g}: {a:.4f}" for T, a in alphas) + extra))

    per_scheme("PJ-rise", "fig07", "φ rises with P̂",
               f"last point >= first by {TREND_RTOL:.0%} and no drop > {FLAT_RTOL:.1%} between neighbours",
               lambda x, y: rises(y))
    per_scheme("r-fall", "fig08", "φ falls with r_j",
               f"last point <= first by {TREND_RTOL:.0%} and no rise > {FLAT_RTOL:.1%} between neighbours",
               lambda x, y: falls(y))
    claims.append(_claim(
        "fig06-observation-frequencies", "fig06", "Fig. 6 compares two observation frequencies of W",
        "the model must define the warden's observation frequency",
        None, "The paper's model has no observation frequency (the warden's radiometer is analysed with "
              "infinitely many samples per slot); MODEL.md §8.7: not reproducible as stated. Fig. 6 here "
              "shows φ against T for the three schemes only."))
    claims[-1]["status"] = "not reproducible as stated"
    return claims


SCHEMES_LABEL = figures.SCHEME_LABELS

#: Sweeps along which every scheme's feasible set only grows (ε: the covert cap rises) or only
#: shrinks (r_j: the robust gains get worse), so its optimal φ must be monotone.
RELAXATIONS = {"eps": ("non-decreasing", "a larger ε raises every covert cap: the feasible set grows"),
               "r_j": ("non-increasing", "larger error disks worsen every robust gain: the feasible set shrinks")}


def consistency_checks(results: dict, base: dict, sweeps: Sequence[Sweep] = SWEEPS) -> list[dict]:
    """Checks of the solver, not claims of the paper: φ must be monotone along relaxations.

    A violation means a solve ended in a worse local optimum than a neighbouring point's plan,
    which is feasible here too (a solver weakness, not a property of the model).
    """
    out = []
    for sweep in sweeps:
        if sweep.key not in RELAXATIONS:
            continue
        direction, why = RELAXATIONS[sweep.key]
        for scheme in SCHEMES:
            xs, ys, _ = _series(results, sweep, scheme, base)
            if len(ys) < 2:
                continue
            seq = ys if direction == "non-decreasing" else [-v for v in ys]
            drop, at = largest_drop(seq)
            ok = drop <= FLAT_RTOL
            where = (f"; worst between {sweep.key} = {xs[at - 1]:g} ({ys[at - 1]:.4g}) and {xs[at]:g} "
                     f"({ys[at]:.4g}): {drop:.2%}" if drop > 0 else "")
            out.append({"id": f"monotone-{sweep.key}-{scheme}", "figure": sweep.figure,
                        "check": f"φ {direction} in {sweep.key} ({SCHEMES_LABEL[scheme]})", "why": why,
                        "criterion": f"no step against the direction larger than {FLAT_RTOL:.1%}",
                        "status": "holds" if ok else "violated",
                        "numbers": f"largest step against the direction {drop:.2%}{where}"})
    return out


# ------------------------------------------------------------------------------ figures

def _T_colors(Ts: Sequence[float]) -> dict[float, Any]:
    cmap = figures.plt.get_cmap("viridis")
    return {T: cmap(0.85 * i / max(len(Ts) - 1, 1)) for i, T in enumerate(Ts)}  # no pale yellow end


LINESTYLES = {"prop": "-", "ben1": "--", "ben2": ":"}


def fig_convergence(results, convergence_T, base):
    fig, ax = figures.new_figure(7.4, 4.4)
    colors = _T_colors(convergence_T)
    for T in convergence_T:
        for scheme in SCHEMES:
            rec = results.get((point_name({"T": T}, base), scheme))
            if rec is None or rec["status"] != "done":
                continue
            trace = rec["plan"]["trace"]
            ax.plot([r["iteration"] for r in trace], [r["cse"] for r in trace], LINESTYLES[scheme], marker="o",
                    markersize=2.5, color=colors[T], label=f"{SCHEMES_LABEL[scheme]}, T = {T:g} s")
    ax.set_xlabel("AO iteration")
    ax.set_ylabel("φ (bit/s/J)")
    ax.xaxis.set_major_locator(figures.MaxNLocator(integer=True))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=1, loc="center left", bbox_to_anchor=(1.02, 0.5))
    ax.set_title("Fig. 2: φ per AO iteration (Prop: the start it kept)")
    return fig


def fig_trajectories_and_power(entries: list[tuple[str, dict, Any, str]], title: str):
    """(a) trajectories and (b) P_S against time, one line per (label, plan doc, color, linestyle)."""
    fig, (ax_a, ax_b) = figures.plt.subplots(1, 2, figsize=(12.5, 4.8), constrained_layout=True,
                                             gridspec_kw={"width_ratios": [1.25, 1]})
    if entries:
        figures.draw_scene(ax_a, entries[0][1]["scenario"])
    for label, doc, color, style in entries:
        q = np.asarray(doc["waypoints"])
        N1 = int(doc["scenario"]["N1"])
        ax_a.plot(q[:, 0], q[:, 1], style, color=color, linewidth=1.4,
                  label=f"{label} (α = {doc['alpha']:.3f})")
        ax_a.plot(q[N1, 0], q[N1, 1], "o", color=color, markersize=5)
        t = figures.slot_times(doc)
        ax_b.plot(t[:N1], doc["P_S"], style, color=color, linewidth=1.4, label=label)
    ax_a.set_title("(a) trajectory of R (dot: end of phase 1)")
    ax_a.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    ax_b.set_xlabel("time (s)")
    ax_b.set_ylabel("P_S (W)")
    ax_b.set_yscale("log")
    ax_b.grid(True, alpha=0.3, which="both")
    ax_b.legend(fontsize=7, loc="best")
    ax_b.set_title("(b) transmit power of S during phase 1")
    fig.suptitle(title)
    return fig


def fig_scheme_powers(results):
    """Fig. 4 (c): P_S and P_R per scheme against time at the default scenario."""
    fig, ax = figures.new_figure(7.0, 3.8)
    for scheme in SCHEMES:
        rec = results.get((_point_key({}), scheme))
        if rec is None or rec["status"] != "done":
            continue
        doc = rec["plan"]
        t = figures.slot_times(doc)
        N1 = int(doc["scenario"]["N1"])
        color = figures.SCHEME_COLORS[scheme]
        ax.plot(t[N1:], doc["P_R"], LINESTYLES[scheme], color=color, label=f"P_R, {SCHEMES_LABEL[scheme]}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("P_R (W)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("Fig. 4 (c): relay power during phase 2")
    return fig


def fig_sweep(results, sweep: Sweep, base, number: str):
    fig, ax = figures.new_figure(7.2, 4.0)
    for scheme in SCHEMES:
        xs, ys, _ = _series(results, sweep, scheme, base)
        ax.plot(xs, ys, LINESTYLES[scheme], marker="o", markersize=4, color=figures.SCHEME_COLORS[scheme],
                label=SCHEMES_LABEL[scheme])
    if sweep.log_x:
        ax.set_xscale("log")
    ax.set_xlabel(sweep.label)
    ax.set_ylabel("φ (bit/s/J)")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title(f"Fig. {number}: φ against {sweep.label.split(' (')[0]}")
    return fig


def fig_T_with_alpha(results, sweep: Sweep, base):
    fig, (ax, ax2) = figures.plt.subplots(2, 1, figsize=(6.4, 6.0), constrained_layout=True, sharex=True)
    for scheme in SCHEMES:
        xs, ys, _ = _series(results, sweep, scheme, base)
        color = figures.SCHEME_COLORS[scheme]
        ax.plot(xs, ys, LINESTYLES[scheme], marker="o", markersize=4, color=color, label=SCHEMES_LABEL[scheme])
        alphas = []
        for x in xs:
            alphas.append(results[(point_name(sweep.changes(x), base), scheme)]["metrics"]["alpha"])
        ax2.plot(xs, alphas, LINESTYLES[scheme], marker="o", markersize=4, color=color, label=SCHEMES_LABEL[scheme])
    ax.set_ylabel("φ (bit/s/J)")
    ax.set_title("Fig. 6: φ against the flight period T")
    ax2.set_ylabel("phase split α")
    ax2.set_xlabel(sweep.label)
    for a in (ax, ax2):
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    return fig


# ------------------------------------------------------------------------------ data files

def csv_text(rows: list[dict]) -> str:
    """Rows of equal keys as CSV text (floats to 10 significant digits), header first."""
    if not rows:
        return ""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: (f"{v:.10g}" if isinstance(v, float) else v) for k, v in row.items()})
    return buf.getvalue()


def _trajectory_rows(entries: list[tuple[str, dict]]) -> list[dict]:
    rows = []
    for label, doc in entries:
        t = np.concatenate([[0.0], figures.slot_times(doc)])
        N1 = int(doc["scenario"]["N1"])
        for n, (x, y) in enumerate(doc["waypoints"]):
            rows.append({"curve": label, "n": n, "t_s": float(t[n]), "x_m": float(x), "y_m": float(y),
                         "phase": 1 if n <= N1 else 2,
                         "P_S_W": float(doc["P_S"][n - 1]) if 1 <= n <= N1 else "",
                         "P_R_W": float(doc["P_R"][n - N1 - 1]) if n > N1 else ""})
    return rows


def rate_bottleneck(plan_doc: dict) -> str:
    """Which phase's term is the min in R̄ (``Averatelowerbound``): would 1% more phase-1 rate raise R̄?"""
    claims = plan_doc["metrics"]["claims"]
    R1, R2 = np.asarray(claims["R1_sec"]), np.asarray(claims["R2_sec"])
    rate = average_rate_lower_bound(plan_doc["alpha"], R1, R2)
    return "phase 1" if average_rate_lower_bound(plan_doc["alpha"], 1.01 * R1, R2) > rate else "phase 2"


def _summary(rec: dict) -> dict:
    out = {"point": rec["point"], "scheme": rec["scheme"], "status": rec["status"], "error": rec["error"]}
    if rec["status"] == "done":
        out.update({"metrics": rec["metrics"], "rate_bottleneck": rate_bottleneck(rec["plan"]), "trace": [{"iteration": r["iteration"], "cse": r["cse"],
                                                           "alpha": r["alpha"]} for r in rec["plan"]["trace"]],
                    "starts": rec["plan"].get("starts", []), "solve_s": rec["timings"].get("solve_s"),
                    "plan_hash": rec["plan_hash"]})
    return out


# ------------------------------------------------------------------------------ main entry

def _claims_markdown(claims: list[dict]) -> str:
    lines = ["| claim | figure | status | criterion | numbers |", "|---|---|---|---|---|"]
    for c in claims:
        def cell(s):
            return str(s).replace("|", "\\|")
        mark = {"reproduced": "✅ reproduced", "not reproduced": "❌ not reproduced"}.get(c["status"], f"⚠️ {c['status']}")
        lines.append(f"| {cell(c['claim'])} | {c['figure']} | {mark} | {cell(c['criterion'])} | {cell(c['numbers'])} |")
    return "\n".join(lines)


def _consistency_markdown(checks: list[dict]) -> str:
    if not checks:
        return "None evaluated."
    lines = ["| check | status | why it must hold | numbers |", "|---|---|---|---|"]
    for c in checks:
        mark = "✅ holds" if c["status"] == "holds" else "❌ violated"
        lines.append(f"| {c['check']} | {mark} | {c['why']} | {c['numbers']} |")
    violated = sum(c["status"] == "violated" for c in checks)
    if violated:
        lines += ["", f"{violated} violated: at those points the solver stopped in a worse local optimum "
                      "than a neighbouring point's plan, which is feasible there too."]
    return "\n".join(lines)


def reproduce_paper(output: Path, workers: int | None = None, executor: str = "local",
                    scheduler: str | None = None, overrides: Sequence[str] = (), progress: bool = True,
                    echo: Callable[[str], None] = print, sweeps: Sequence[Sweep] = SWEEPS,
                    convergence_T: Sequence[float] = CONVERGENCE_T, command_line: str | None = None) -> dict:
    """Solve every point of Figs. 2-8, write figures, data and claims into ``output``; returns the summary."""
    from tqdm import tqdm

    from verify.provenance import git_commit, machine, package_versions
    from verify.executors import make_executor
    from verify.runner import execute_specs

    try:
        base_scenario = build_scenario(None, (*PAPER_OVERRIDES, *overrides))
    except ScenarioError as err:
        from verify.campaign import CampaignError

        raise CampaignError(str(err)) from None
    base = base_scenario.to_dict()
    points = paper_points(base, sweeps, convergence_T)
    specs = _specs(base, points)
    echo(f"paper: {len(points)} scenario points x {len(SCHEMES)} schemes = {len(specs)} solves")
    results: dict[tuple[str, str], dict] = {}
    t0 = time.perf_counter()
    bar = tqdm(total=len(specs), unit="solve", desc="paper", disable=not progress, dynamic_ncols=True)
    try:
        with make_executor(executor, workers, scheduler) as pool:
            execute_specs(specs, pool, on_result=lambda rec: results.__setitem__((rec_point(rec), rec["scheme"]), rec),
                          bar=bar)
    finally:
        bar.close()
    wall = time.perf_counter() - t0

    output.mkdir(parents=True, exist_ok=True)
    (output / "data").mkdir(exist_ok=True)
    files: dict[str, str] = {}

    def save(fig, name):
        (output / name).write_bytes(figures.to_png(fig, dpi=120))
        files[name] = name

    def data(name, text):
        write_text_atomic(output / "data" / name, text)

    # Fig. 2
    save(fig_convergence(results, convergence_T, base), "fig02_convergence.png")
    data("fig02_convergence.csv", csv_text([
        {"T_s": T, "scheme": s, "iteration": r["iteration"], "phi_bit_per_s_per_J": r["cse"], "alpha": r["alpha"]}
        for T in convergence_T for s in SCHEMES
        if results.get((point_name({"T": T}, base), s), {}).get("status") == "done"
        for r in results[(point_name({"T": T}, base), s)]["plan"]["trace"]]))
    # Fig. 3
    colors = _T_colors(convergence_T)
    entries3 = [(f"T = {T:g} s", results[(point_name({"T": T}, base), "prop")]["plan"], colors[T], "-")
                for T in convergence_T if results.get((point_name({"T": T}, base), "prop"), {}).get("status") == "done"]
    save(fig_trajectories_and_power(entries3, "Fig. 3: Prop's trajectory and source power for different T"),
         "fig03_trajectory_power_T.png")
    data("fig03_trajectory_power_T.csv", csv_text(_trajectory_rows([(lab, doc) for lab, doc, _, _ in entries3])))
    # Fig. 4
    entries4 = [(SCHEMES_LABEL[s], results[(_point_key({}), s)]["plan"], figures.SCHEME_COLORS[s], LINESTYLES[s])
                for s in SCHEMES if results.get((_point_key({}), s), {}).get("status") == "done"]
    save(fig_trajectories_and_power(entries4, f"Fig. 4: trajectory and source power per scheme (T = {base['T']:g} s)"),
         "fig04_trajectory_power_schemes.png")
    save(fig_scheme_powers(results), "fig04c_relay_power_schemes.png")
    data("fig04_trajectory_power_schemes.csv", csv_text(_trajectory_rows([(lab, doc) for lab, doc, _, _ in entries4])))
    # Figs. 5-8
    numbers = {"fig05": "5", "fig06": "6", "fig07": "7", "fig08": "8"}
    for sweep in sweeps:
        name = f"{sweep.figure}_phi_vs_{sweep.key}"
        if sweep.figure == "fig06":
            save(fig_T_with_alpha(results, sweep, base), f"{name}.png")
        else:
            save(fig_sweep(results, sweep, base, numbers[sweep.figure]), f"{name}.png")
        rows = []
        for value in sweep.values:
            for s in SCHEMES:
                rec = results.get((point_name(sweep.changes(value), base), s))
                m = rec["metrics"] if rec and rec["status"] == "done" else {}
                rows.append({sweep.key: value, "scheme": s, "status": rec["status"] if rec else "missing",
                             "phi_bit_per_s_per_J": m.get("cse", ""), "alpha": m.get("alpha", ""),
                             "rate_avg_bit_per_s": m.get("rate_avg", ""), "energy_J": m.get("energy", ""),
                             "energy_exact_J": m.get("energy_exact", ""), "iterations": m.get("iterations", "")})
        data(f"{name}.csv", csv_text(rows))

    claims = evaluate_claims(results, base, sweeps, convergence_T)
    consistency = consistency_checks(results, base, sweeps)
    failures = [{"point": r["point"], "scheme": r["scheme"], "error": r["error"]}
                for r in results.values() if r["status"] != "done"]
    summary = {
        "format": "covert-relay-paper-reproduction", "version": "1.0",
        "command_line": command_line or "python -m verify paper -o reports/paper",
        "base_scenario": base, "overrides": list(overrides),
        "sweeps": [{"figure": s.figure, "key": s.key, "values": list(s.values), "label": s.label} for s in sweeps],
        "convergence_T": list(convergence_T), "solves": len(specs), "wall_s": wall,
        "workers": workers, "executor": executor, "claims": claims, "consistency": consistency,
        "failures": failures,
        "figures": sorted(files), "provenance": {"versions": package_versions(), "git": git_commit(),
                                                 "machine": machine()},
        "results": [_summary(r) for r in sorted(results.values(), key=lambda r: (rec_point(r), r["scheme"]))],
    }
    write_json_atomic(summary, output / "paper.json")
    write_json_atomic({"claims": claims, "consistency": consistency}, output / "claims.json")
    write_text_atomic(output / "README.md", _readme(summary, claims, failures))
    return summary


def _bottleneck_note(summary: dict) -> str:
    """Where the phase-2 term limits R̄, a looser covert constraint (ε, P̂) cannot raise φ."""
    counts: dict[str, list[int]] = {}
    for r in summary["results"]:
        if r["status"] == "done":
            c = counts.setdefault(r["scheme"], [0, 0])
            c[0] += r["rate_bottleneck"] == "phase 2"
            c[1] += 1
    parts = ", ".join(f"{SCHEMES_LABEL[s]} {c[0]} of {c[1]}" for s, c in counts.items())
    return (f"Points where phase 2 is the smaller term of R̄ (`Averatelowerbound`), so that a higher "
            f"phase-1 rate — what a larger ε or P̂ buys — cannot raise R̄: {parts}. Flat curves of a scheme "
            f"against ε or P̂ come from this, not from the solver (`rate_bottleneck` in paper.json).")


def rec_point(rec: dict) -> str:
    return rec["point"]["point"]


def _readme(summary: dict, claims: list[dict], failures: list[dict]) -> str:
    reproduced = sum(c["status"] == "reproduced" for c in claims)
    prov = summary["provenance"]
    git = prov["git"]
    m = prov["machine"]
    sweeps = "\n".join(f"- {s['figure']}: {s['label']} in {{{', '.join(f'{v:g}' for v in s['values'])}}}"
                       for s in summary["sweeps"])
    fail_text = ("\n".join(f"- {f['scheme']} at {f['point'] or 'default'}: {f['error']}" for f in failures)
                 if failures else "None: every solve returned a feasible plan.")
    over = (" with " + " ".join(f"--set {o}" for o in summary["overrides"])) if summary["overrides"] else ""
    return f"""# The paper's Figs. 2–8, reproduced

Regenerate with:

```bash
{summary['command_line']}
```

{summary['solves']} solves (Prop, Ben1, Ben2 at every point) took {summary['wall_s']:.0f} s wall on
{m.get('cpu_count')} cores ({summary['executor']} executor){over}. Base scenario: the paper's Table 2 as
`shared/MODEL.md` reads it (T = {summary['base_scenario']['T']:g} s, N1 = N2 = {summary['base_scenario']['N1']},
ψ = {10 * math.log10(summary['base_scenario']['psi']):g} dB, B = {summary['base_scenario']['B']:g} Hz).
Commit `{git.get('commit')}`{' (with local changes)' if git.get('dirty') else ''}.

The paper prints no axis values for Figs. 5–8; the sweeps are ours:

{sweeps}

## Claims

{reproduced} of {len(claims)} claims reproduced. Each is tested by `verify.paper.evaluate_claims`
on the solved data (criterion column); the numbers are what the test looked at.

{_claims_markdown(claims)}

## Consistency checks of the solver (not claims of the paper)

{_consistency_markdown(summary["consistency"])}

## Figures

Data behind every figure: `data/*.csv`; every solve with its metrics, trace and starts: `paper.json`.

### Fig. 2 — convergence
![Fig. 2](fig02_convergence.png)

Prop's curve is the AO run of the start Prop kept (Prop runs several starts: Ben2's solution, a
detour through the S/W area, Ben1's solution — MODEL.md §8.6); its iteration 0 is that start's value.

### Fig. 3 — Prop's trajectory and source power for T ∈ {{{', '.join(f'{t:g}' for t in summary['convergence_T'])}}} s
![Fig. 3](fig03_trajectory_power_T.png)

### Fig. 4 — trajectory and powers per scheme
![Fig. 4](fig04_trajectory_power_schemes.png)
![Fig. 4c](fig04c_relay_power_schemes.png)

### Fig. 5 — φ against ε
![Fig. 5](fig05_phi_vs_eps.png)

### Fig. 6 — φ (and α) against T
![Fig. 6](fig06_phi_vs_T.png)

The paper's Fig. 6 shows "two observation frequencies of W", which its model does not define
(MODEL.md §8.7): that part cannot be reproduced as stated, and this figure shows the three schemes.

### Fig. 7 — φ against P̂
![Fig. 7](fig07_phi_vs_P_J_max.png)

### Fig. 8 — φ against r_j (r_W = r_E = r_j)
![Fig. 8](fig08_phi_vs_r_j.png)

## Solves that failed

{fail_text}

## Notes

- Ben1's α is fixed at 0.5 and Ben2 flies the straight line q_I → q_F (MODEL.md §7).
- {_bottleneck_note(summary)}
- Versions: {', '.join(f"{k} {v}" for k, v in prov['versions'].items())}.
"""
