"""Figures of plans and their checks (matplotlib, Agg), and their embedding as data URIs.

Every figure labels its axes with units. The functions take plan documents (and check or
flight documents) and return a :class:`matplotlib.figure.Figure`; :func:`to_png` and
:func:`to_data_uri` serialize one and close it.
"""

from __future__ import annotations

import base64
import io
from typing import Any, Iterable, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from planner import model  # noqa: E402

PHASE_COLORS = ("tab:blue", "tab:orange")
NODE_STYLE = {
    "q_S": ("S", "^", "tab:green"), "q_D": ("D", "s", "tab:green"),
    "q_W": ("W (est.)", "X", "tab:red"), "q_E": ("E (est.)", "P", "tab:purple"),
    "q_I": ("q_I", "o", "black"), "q_F": ("q_F", "D", "black"),
}
SCHEME_COLORS = {"prop": "tab:blue", "ben1": "tab:orange", "ben2": "tab:green"}
SCHEME_LABELS = {"prop": "Prop", "ben1": "Ben1", "ben2": "Ben2"}


def new_figure(width: float = 6.4, height: float = 4.2, ncols: int = 1) -> tuple[Figure, Any]:
    """A figure of ``ncols`` axes side by side, ``width`` x ``height`` in inches."""
    return plt.subplots(1, ncols, figsize=(width, height), constrained_layout=True)


def to_png(fig: Figure, dpi: int = 110) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()


def to_data_uri(fig: Figure, dpi: int = 110) -> str:
    """The figure as a ``data:image/png;base64,...`` URI (the report embeds every figure)."""
    return "data:image/png;base64," + base64.b64encode(to_png(fig, dpi)).decode("ascii")


# ------------------------------------------------------------------------------ scene

def draw_scene(ax, scenario: dict, nodes: Iterable[str] = ("q_S", "q_D", "q_W", "q_E", "q_I", "q_F"),
               legend_nodes: bool = True) -> None:
    """Ground nodes, and the warden's and eavesdropper's error disks (radius r_W, r_E)."""
    for key, radius_key, color in (("q_W", "r_W", "tab:red"), ("q_E", "r_E", "tab:purple")):
        r = float(scenario[radius_key])
        if r > 0:
            ax.add_patch(Circle(scenario[key], r, facecolor=color, alpha=0.15, edgecolor=color,
                                linestyle="--", label=f"{key[-1]} error disk (r = {r:g} m)"))
    for key in nodes:
        label, marker, color = NODE_STYLE[key]
        x, y = scenario[key]
        ax.plot([x], [y], marker=marker, color=color, linestyle="none", markersize=8,
                label=label if legend_nodes else None)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)


def trajectory_figure(plan_doc: dict, flown: Sequence[Sequence[float]] | None = None,
                      title: str | None = None) -> Figure:
    """The planned trajectory by phase, ground nodes and error disks (and a flown track if given)."""
    sc = plan_doc["scenario"]
    q = np.asarray(plan_doc["waypoints"], dtype=float)
    N1 = int(sc["N1"])
    fig, ax = new_figure(7.6, 4.6)
    draw_scene(ax, sc)
    ax.plot(q[:N1 + 1, 0], q[:N1 + 1, 1], "-o", color=PHASE_COLORS[0], markersize=2.5,
            label=f"phase 1 (α = {plan_doc['alpha']:.3f})")
    ax.plot(q[N1:, 0], q[N1:, 1], "-o", color=PHASE_COLORS[1], markersize=2.5, label="phase 2")
    if flown is not None and len(flown):
        track = np.asarray(flown, dtype=float)
        ax.plot(track[:, 0], track[:, 1], color="black", linewidth=1.0, alpha=0.7, label="flown (mock)")
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    ax.set_title(title or f"Trajectory ({SCHEME_LABELS.get(plan_doc['scheme'], plan_doc['scheme'])}, "
                          f"H = {sc['H']:g} m)")
    return fig


def slot_times(plan_doc: dict) -> np.ndarray:
    """End time of every slot n = 1..N, s (slot n is the relay at q[n], docs/model.md §1)."""
    sc = plan_doc["scenario"]
    return np.cumsum(model.segment_durations(plan_doc["alpha"], sc["T"], sc["N1"], sc["N2"]))


def power_figure(plan_doc: dict) -> Figure:
    """P_S per phase-1 slot with its robust covert cap (top) and P_R per phase-2 slot (bottom)."""
    sc = plan_doc["scenario"]
    N1 = int(sc["N1"])
    t = slot_times(plan_doc)
    cap = np.asarray(plan_doc["metrics"]["claims"]["covert_cap"], dtype=float)
    P_S = np.asarray(plan_doc["P_S"], dtype=float)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6.4, 4.6), constrained_layout=True, sharex=True)
    top.plot(t[:N1], P_S, "-o", markersize=2.5, color=PHASE_COLORS[0], label="P_S (source)")
    top.plot(t[:N1], cap, ":", color="tab:red", label="robust covert cap (P2b)")
    top.axhline(sc["P_S_max"], color="grey", linewidth=0.8, linestyle="--", label="P_S,max")
    top.set_ylim(0, 1.15 * max(float(P_S.max(initial=0.0)), 1e-12) if P_S.max(initial=0) < 0.5 * sc["P_S_max"]
                 else 1.1 * sc["P_S_max"])
    top.set_ylabel("P_S (W)")
    top.set_title("Power schedule: phase 1 (source), phase 2 (relay)")
    bottom.plot(t[N1:], plan_doc["P_R"], "-o", markersize=2.5, color=PHASE_COLORS[1], label="P_R (relay)")
    bottom.axhline(sc["P_R_max"], color="grey", linewidth=0.8, linestyle="--", label="P_R,max")
    bottom.set_ylim(-0.05 * sc["P_R_max"], 1.1 * sc["P_R_max"])
    bottom.set_ylabel("P_R (W)")
    bottom.set_xlabel("time (s)")
    for ax in (top, bottom):
        ax.axvline(t[N1 - 1], color="grey", linewidth=0.8, linestyle="-.")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    return fig


def convergence_figure(plan_doc: dict) -> Figure:
    """φ against AO iteration for the start the plan kept (and the other starts' final values)."""
    trace = plan_doc.get("trace") or []
    fig, ax = new_figure(6.4, 3.6)
    if trace:
        it = [row["iteration"] for row in trace]
        phi = [row["cse"] for row in trace]
        start = trace[0].get("start", "")
        ax.plot(it, phi, "-o", markersize=3, label=f"kept start '{start}'" if start else "AO")
    for s in plan_doc.get("starts", []):
        if not s.get("used"):
            ax.axhline(s["cse"], linewidth=0.7, linestyle=":", color="grey")
    if plan_doc.get("starts"):
        ax.plot([], [], linestyle=":", color="grey", label="other starts' final φ")
    ax.set_xlabel("AO iteration")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("φ (bit/s/J)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    ax.set_title("Convergence of the alternating optimization")
    return fig


def dep_margin_figure(plan_doc: dict, empirical: dict[str, dict[str, Sequence[float]]] | None = None) -> Figure:
    """DEP margin DEP(n) - (1 - ε) per phase-1 slot: the plan's robust bound and Monte-Carlo estimates.

    ``empirical`` maps a label to ``{"estimate": [...], "lower": [...], "upper": [...]}`` (the
    interval is optional and drawn as a band).
    """
    sc = plan_doc["scenario"]
    eps = float(sc["eps"])
    dep = np.asarray(plan_doc["metrics"]["claims"]["dep_lower"], dtype=float)
    slots = np.arange(1, len(dep) + 1)
    fig, ax = new_figure(6.4, 4.4)
    ax.plot(slots, dep - (1 - eps), "-o", markersize=3, color="black", label="robust bound of the plan")
    for name, series in (empirical or {}).items():
        est = np.asarray(series["estimate"], dtype=float)
        x = np.arange(1, len(est) + 1)
        line, = ax.plot(x, est - (1 - eps), "-", linewidth=1.2, label=name)
        if "lower" in series and "upper" in series:
            ax.fill_between(x, np.asarray(series["lower"]) - (1 - eps), np.asarray(series["upper"]) - (1 - eps),
                            color=line.get_color(), alpha=0.2, linewidth=0)
    ax.axhline(0.0, color="tab:red", linewidth=1.0, linestyle="--", label="requirement DEP = 1 - ε")
    ax.set_xlabel("phase-1 slot n")
    ax.set_ylabel("DEP(n) - (1 - ε)  (probability)")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=2)
    ax.set_title(f"Covertness margin per slot (ε = {eps:g}; bands: confidence intervals)")
    return fig
