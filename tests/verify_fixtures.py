"""Shared helpers of the verify tests: small campaign files, CLI calls, store reads."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
from pathlib import Path

from verify.store import JSON_COLUMNS

REPO = Path(__file__).resolve().parent.parent
PYTHON = sys.executable



def small_campaign(name: str, schemes: tuple[str, ...], seed: int, slots: int, tables: str) -> str:
    """A campaign file: ``schemes`` at one seed, N1 = N2 = ``slots``, then ``tables`` (TOML)."""
    listed = ", ".join(f'"{s}"' for s in schemes)
    return (f'name = "{name}"\nschemes = [{listed}]\nseeds = [{seed}]\n\n'
            f"[scenario]\nN1 = {slots}\nN2 = {slots}\n\n{tables}")


#: A tiny campaign: 2 schemes x 2 radii x 1 seed; r_W = 500 m is larger than |q_S - q_W| (158 m),
#: so those runs must be recorded as failed while the others complete.
TINY_CAMPAIGN = small_campaign("tiny", ("ben2", "prop"), 7, 6, "[sweep.grid]\nr_W = [15, 500]\n")

#: Only valid points: used for determinism and executor-equivalence checks.
VALID_CAMPAIGN = small_campaign("valid", ("ben2", "ben1"), 3, 6, "[sweep.zip]\neps = [0.005, 0.02]\nr_E = [10, 20]\n")


def write_campaign(directory: Path, text: str, name: str = "campaign.toml") -> Path:
    path = Path(directory) / name
    path.write_text(text)
    return path


def run_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    """``python -m verify ARGS`` in a subprocess (bounded), from the repository root."""
    env_path = str(REPO)
    return subprocess.run([PYTHON, "-m", "verify", *args], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout, env={**_env(), "PYTHONPATH": env_path})


def _env() -> dict:
    import os

    return {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


def store_rows(directory: Path) -> list[dict]:
    """Every run row of a campaign store, JSON columns decoded."""
    conn = sqlite3.connect(Path(directory) / "campaign.sqlite")
    conn.row_factory = sqlite3.Row
    try:
        rows = [dict(r) for r in conn.execute("SELECT * FROM runs ORDER BY idx")]
    finally:
        conn.close()
    for row in rows:
        for key in JSON_COLUMNS:
            if row.get(key) is not None:
                row[key] = json.loads(row[key])
    return rows


def comparable(row: dict) -> dict:
    """The parts of a run that must not depend on when, where or how fast it ran."""
    plan = row["plan"]
    return {
        "run_id": row["run_id"], "status": row["status"], "error": row["error"],
        "verdicts": row["verdicts"], "overall": row["overall"], "metrics": row["metrics"],
        "planner_checks": row["planner_checks"],
        "design": None if plan is None else {k: plan[k] for k in ("alpha", "waypoints", "P_S", "P_R", "metrics",
                                                                  "trace")},
        # the check cites the plan's hash, which covers the solver's wall time: compare the rest
        "montecarlo": _without_plan_hash(row.get("montecarlo")),
    }


def _without_plan_hash(doc):
    if not isinstance(doc, dict):
        return doc
    out = dict(doc)
    if isinstance(out.get("plan"), dict):
        out["plan"] = {k: v for k, v in out["plan"].items() if k != "hash"}
    return out
