"""Planner-only sweeps: one campaign run per scenario point and scheme, solved on an executor.

The paper reproduction, the price of certainty and the price of flight-readiness each solve a
list of scenario points with the three schemes through the campaign's executor and run function
(:func:`verify.runs.runner.execute_specs`), without checks or flights.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

from foundation.io import write_bytes_atomic, write_json_atomic, write_text_atomic

from verify.campaign.identity import config_hash
from verify.campaign.model import PlannerSettings, RunSpec


def sweep_specs(tag: str, base: dict[str, Any], points: Sequence[tuple[dict[str, Any], dict[str, Any]]],
                schemes: Sequence[str]) -> list[dict]:
    """One planner-only run per (point, scenario changes) and scheme, points outermost.

    ``tag`` names the sweep in each run's identity, so that two sweeps never share a run id.
    """
    planner = PlannerSettings().model_dump()
    specs = []
    for point, changes in points:
        for scheme in schemes:
            scenario = {**base, **changes}
            run_id = config_hash({tag: True, "scenario": scenario, "scheme": scheme, "planner": planner})
            specs.append(RunSpec(run_id=run_id, index=len(specs), point=dict(point), scenario=scenario,
                                 scheme=scheme, seed=0, planner=planner).as_dict())
    return specs


def solve_sweep(specs: list[dict], desc: str, workers: int | None = None, executor: str = "local",
                scheduler: str | None = None, progress: bool = True) -> list[dict]:
    """Solve every run through the campaign executor; the records in completion order."""
    from tqdm import tqdm

    from verify.runs.runner import execute_specs
    from verify.runs.workers import make_executor

    records: list[dict] = []
    with (tqdm(total=len(specs), unit="solve", desc=desc, disable=not progress, dynamic_ncols=True) as bar,
          make_executor(executor, workers, scheduler) as pool):
        execute_specs(specs, pool, on_result=records.append, bar=bar)
    return records


def readme_head(summary: dict, title: str, about: str, figure: str) -> list[str]:
    """The first lines of a sweep's README: its ``title``, how to regenerate it, what it cost and on
    which scenario (followed by ``about``, what the sweep is about), and its ``figure``
    (``(alt text, file name)``); the caller adds the findings."""
    overrides = summary["overrides"]
    regenerate = (f"Regenerate: `{summary['command_line']}` ({summary['solves']} solves, {summary['wall_s']:.0f} s on "
                  f"{summary['machine'].get('cpu_count')} cores). Scenario: the default one"
                  f"{' with ' + ', '.join(overrides) if overrides else ''}")
    alt, name = figure
    return [f"# {title}", "", f"{regenerate}{about}", "", f"![{alt}]({name})", ""]


def write_sweep_report(output: Path, name: str, figure, rows: list[dict], columns: Sequence[str], summary: dict,
                       readme: str) -> None:
    """Write a sweep's ``name.png`` (``figure``), its data ``data/name.csv`` (``columns`` of
    ``rows``, None as empty), ``name.json`` (``summary``) and ``README.md`` into ``output``."""
    from verify.paper.figures import csv_text
    from verify.plan_figures import to_png

    (output / "data").mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(output / f"{name}.png", to_png(figure, dpi=120))
    write_text_atomic(output / "data" / f"{name}.csv",
                      csv_text([{k: ("" if r[k] is None else r[k]) for k in columns} for r in rows]))
    write_json_atomic(summary, output / f"{name}.json")
    write_text_atomic(output / "README.md", readme)
