"""The paper's figures (Figs. 2-8) drawn from solved results, and the PNG and CSV files behind them.

Drawing primitives (scene, slot times, scheme colours, PNG encoding) are :mod:`verify.plan_figures`'s,
shared with the compliance report.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from foundation.io import write_bytes_atomic, write_text_atomic
from verify import plan_figures
from verify.plan_figures import SCHEME_COLORS, SCHEME_LABELS
from verify.paper.sweeps import SCHEMES, Results, Sweep

LINESTYLES = {"prop": "-", "ben1": "--", "ben2": ":"}
#: The figure number of each sweep's figure.
SWEEP_NUMBERS = {"fig05": "5", "fig06": "6", "fig07": "7", "fig08": "8"}
PHI_LABEL = "φ (bit/s/J)"


def _T_colors(Ts: Sequence[float]) -> dict[float, Any]:
    cmap = plan_figures.plt.get_cmap("viridis")
    return {T: cmap(0.85 * i / max(len(Ts) - 1, 1)) for i, T in enumerate(Ts)}  # no pale yellow end


def fig_convergence(results: Results, convergence_T: Sequence[float]):
    """Fig. 2: φ per AO iteration for every T and scheme."""
    fig, ax = plan_figures.new_figure(7.4, 4.4)
    colors = _T_colors(convergence_T)
    for T in convergence_T:
        for scheme in SCHEMES:
            rec = results.done({"T": T}, scheme)
            if rec is None:
                continue
            trace = rec["plan"]["trace"]
            ax.plot([r["iteration"] for r in trace], [r["cse"] for r in trace], LINESTYLES[scheme], marker="o",
                    markersize=2.5, color=colors[T], label=f"{SCHEME_LABELS[scheme]}, T = {T:g} s")
    ax.set_xlabel("AO iteration")
    ax.set_ylabel(PHI_LABEL)
    ax.xaxis.set_major_locator(plan_figures.MaxNLocator(integer=True))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=1, loc="center left", bbox_to_anchor=(1.02, 0.5))
    ax.set_title("Fig. 2: φ per AO iteration (Prop: the start it kept)")
    return fig


def fig_trajectories_and_power(entries: list[tuple[str, dict, Any, str]], title: str):
    """(a) trajectories and (b) P_S against time, one line per (label, plan doc, color, linestyle)."""
    fig, (ax_a, ax_b) = plan_figures.plt.subplots(1, 2, figsize=(12.5, 4.8), constrained_layout=True,
                                             gridspec_kw={"width_ratios": [1.25, 1]})
    if entries:
        plan_figures.draw_scene(ax_a, entries[0][1]["scenario"])
    for label, doc, color, style in entries:
        q = np.asarray(doc["waypoints"])
        N1 = int(doc["scenario"]["N1"])
        ax_a.plot(q[:, 0], q[:, 1], style, color=color, linewidth=1.4,
                  label=f"{label} (α = {doc['alpha']:.3f})")
        ax_a.plot(q[N1, 0], q[N1, 1], "o", color=color, markersize=5)
        t = plan_figures.slot_times(doc)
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


def fig_scheme_powers(results: Results):
    """Fig. 4 (c): P_R per scheme against time at the default scenario."""
    fig, ax = plan_figures.new_figure(7.0, 3.8)
    for scheme in SCHEMES:
        rec = results.done({}, scheme)
        if rec is None:
            continue
        doc = rec["plan"]
        t = plan_figures.slot_times(doc)
        N1 = int(doc["scenario"]["N1"])
        ax.plot(t[N1:], doc["P_R"], LINESTYLES[scheme], color=SCHEME_COLORS[scheme],
                label=f"P_R, {SCHEME_LABELS[scheme]}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("P_R (W)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("Fig. 4 (c): relay power during phase 2")
    return fig


def _plot_schemes(ax, results: Results, sweep: Sweep, metric=None) -> None:
    """One line per scheme of a metric (φ by default) along a sweep."""
    for scheme in SCHEMES:
        xs, ys, _ = results.series(sweep, scheme) if metric is None else results.series(sweep, scheme, metric)
        ax.plot(xs, ys, LINESTYLES[scheme], marker="o", markersize=4, color=SCHEME_COLORS[scheme],
                label=SCHEME_LABELS[scheme])


def fig_sweep(results: Results, sweep: Sweep):
    """Figs. 5, 7, 8: φ against the swept quantity."""
    fig, ax = plan_figures.new_figure(7.2, 4.0)
    _plot_schemes(ax, results, sweep)
    if sweep.log_x:
        ax.set_xscale("log")
    ax.set_xlabel(sweep.label)
    ax.set_ylabel(PHI_LABEL)
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title(f"Fig. {SWEEP_NUMBERS[sweep.figure]}: φ against {sweep.label.split(' (')[0]}")
    return fig


def fig_T_with_alpha(results: Results, sweep: Sweep):
    """Fig. 6: φ and α against T."""
    fig, (ax, ax2) = plan_figures.plt.subplots(2, 1, figsize=(6.4, 6.0), constrained_layout=True, sharex=True)
    _plot_schemes(ax, results, sweep)
    _plot_schemes(ax2, results, sweep, lambda rec: rec["metrics"]["alpha"])
    ax.set_ylabel(PHI_LABEL)
    ax.set_title("Fig. 6: φ against the flight period T")
    ax2.set_ylabel("phase split α")
    ax2.set_xlabel(sweep.label)
    for a in (ax, ax2):
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    return fig


# ------------------------------------------------------------------------------ data behind them

def csv_text(rows: list[dict]) -> str:
    """Rows as CSV (floats with 10 significant digits)."""
    if not rows:
        return ""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: (f"{v:.10g}" if isinstance(v, float) else v) for k, v in row.items()})
    return buf.getvalue()


def trajectory_rows(entries: list[tuple[str, dict]]) -> list[dict]:
    """Waypoints, times and powers of each (label, plan document)."""
    rows = []
    for label, doc in entries:
        t = np.concatenate([[0.0], plan_figures.slot_times(doc)])
        N1 = int(doc["scenario"]["N1"])
        for n, (x, y) in enumerate(doc["waypoints"]):
            rows.append({"curve": label, "n": n, "t_s": float(t[n]), "x_m": float(x), "y_m": float(y),
                         "phase": 1 if n <= N1 else 2,
                         "P_S_W": float(doc["P_S"][n - 1]) if 1 <= n <= N1 else "",
                         "P_R_W": float(doc["P_R"][n - N1 - 1]) if n > N1 else ""})
    return rows


def convergence_rows(results: Results, convergence_T: Sequence[float]) -> list[dict]:
    return [{"T_s": T, "scheme": s, "iteration": r["iteration"], "phi_bit_per_s_per_J": r["cse"], "alpha": r["alpha"]}
            for T in convergence_T for s in SCHEMES if (rec := results.done({"T": T}, s)) is not None
            for r in rec["plan"]["trace"]]


def sweep_rows(results: Results, sweep: Sweep) -> list[dict]:
    rows = []
    for value in sweep.values:
        for s in SCHEMES:
            rec = results.get(sweep.changes(value), s)
            m = rec["metrics"] if rec and rec["status"] == "done" else {}
            rows.append({sweep.key: value, "scheme": s, "status": rec["status"] if rec else "missing",
                         "phi_bit_per_s_per_J": m.get("cse", ""), "alpha": m.get("alpha", ""),
                         "rate_avg_bit_per_s": m.get("rate_avg", ""), "energy_J": m.get("energy", ""),
                         "energy_exact_J": m.get("energy_exact", ""), "iterations": m.get("iterations", "")})
    return rows


class FigureWriter:
    """Writes PNGs into ``output`` and their data into ``output/data``; remembers the PNG names."""

    def __init__(self, output: Path):
        self.output = output
        self.names: list[str] = []
        (output / "data").mkdir(parents=True, exist_ok=True)

    def figure(self, fig, name: str) -> None:
        write_bytes_atomic(self.output / name, plan_figures.to_png(fig, dpi=120))
        self.names.append(name)

    def data(self, name: str, rows: list[dict]) -> None:
        write_text_atomic(self.output / "data" / name, csv_text(rows))


def write_figures(output: Path, results: Results, sweeps: Sequence[Sweep],
                  convergence_T: Sequence[float]) -> list[str]:
    """Every figure of the paper and its data; returns the PNG file names, sorted."""
    out = FigureWriter(output)
    out.figure(fig_convergence(results, convergence_T), "fig02_convergence.png")
    out.data("fig02_convergence.csv", convergence_rows(results, convergence_T))
    colors = _T_colors(convergence_T)
    entries3 = [(f"T = {T:g} s", rec["plan"], colors[T], "-") for T in convergence_T
                if (rec := results.done({"T": T}, "prop")) is not None]
    out.figure(fig_trajectories_and_power(entries3, "Fig. 3: Prop's trajectory and source power for different T"),
               "fig03_trajectory_power_T.png")
    out.data("fig03_trajectory_power_T.csv", trajectory_rows([(lab, doc) for lab, doc, _, _ in entries3]))
    entries4 = [(SCHEME_LABELS[s], rec["plan"], SCHEME_COLORS[s], LINESTYLES[s]) for s in SCHEMES
                if (rec := results.done({}, s)) is not None]
    T = results.base["T"]
    out.figure(fig_trajectories_and_power(entries4, f"Fig. 4: trajectory and source power per scheme (T = {T:g} s)"),
               "fig04_trajectory_power_schemes.png")
    out.figure(fig_scheme_powers(results), "fig04c_relay_power_schemes.png")
    out.data("fig04_trajectory_power_schemes.csv", trajectory_rows([(lab, doc) for lab, doc, _, _ in entries4]))
    for sweep in sweeps:
        name = f"{sweep.figure}_phi_vs_{sweep.key}"
        fig = fig_T_with_alpha(results, sweep) if sweep.figure == "fig06" else fig_sweep(results, sweep)
        out.figure(fig, f"{name}.png")
        out.data(f"{name}.csv", sweep_rows(results, sweep))
    return sorted(out.names)
