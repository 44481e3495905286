"""The compliance report of a campaign: ``report.html`` (self-contained), ``report.json``, ``report.md``.

Reads only the campaign store. The report opens with the verdict table (per requirement and
source: how many runs PASS / FAIL / INCONCLUSIVE, and how many were not checked), then the
worst case of every requirement with its slot and margin, the failed runs with their errors,
per-run detail (trajectory with error disks, power schedule, convergence trace, DEP margin per
slot) and ends with provenance (command lines, campaign file, seeds, package versions, git
commit, machine). ``report.json`` is the same content as data (schema
``verify/schemas/report.schema.json``); the HTML verdict table is rendered from it.
"""

from __future__ import annotations

import json
import math
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import jinja2

from verify import plan_figures
from foundation.io import remove_stale_temporaries, write_json_atomic, write_text_atomic
from foundation.schemas import Schema
from verify.store import STORE_NAME, CampaignStore, StoreError
from verify.report_rows import VERDICT_ORDER, parse_row_key, row_label, row_sort_key, run_checks

REPORT_FORMAT = "covert-relay-report"
REPORT_VERSION = "1.0"
REPORT_SCHEMA = Schema("verify", "report")
#: Runs shown with figures; beyond this, the worst runs (FAIL first) are shown.
DEFAULT_DETAIL_LIMIT = 24
#: The numbers of a run's metrics record the report shows (None where the value was not finite).
SHOWN_METRICS = ("cse", "rate_avg", "energy", "alpha", "iterations")
#: What reading a stored field of the wrong shape raises (a key missing, a string for a dict, ...).
_SHAPE_ERRORS = (KeyError, TypeError, AttributeError, IndexError, ValueError)


def _row_problem(row: dict) -> str | None:
    """What is wrong with the fields of a stored run that the report formats, or None."""
    for key, verdict in (row["verdicts"] or {}).items():
        if verdict not in VERDICT_ORDER:
            return f"column 'verdicts' gives {str(verdict)[:40]!r} for {key[:60]!r}, not a verdict"
    for key, check in run_checks(row):
        if not isinstance(check, dict) or check.get("verdict") not in VERDICT_ORDER:
            return f"check {key[:60]!r} has no verdict"
    metrics = row["metrics"]
    for key in SHOWN_METRICS if metrics is not None else ():
        value = metrics.get(key, "missing")
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))):
            return f"column 'metrics' lacks the number '{key}'"
    return None


@contextmanager
def stored_run(store: Path, row: dict):
    """Read a stored run's fields: a field of the wrong shape (valid JSON, but not what a campaign
    writes) raises :class:`StoreError`, one line naming the store file and the run."""
    where = f"{store}: run {str(row.get('run_id'))[:16]!r} ({str(row.get('label'))[:60]})"
    try:
        problem = _row_problem(row)
        if problem is None:
            yield
            return
    except _SHAPE_ERRORS as err:
        problem = f"a field is missing or of the wrong type ({type(err).__name__}: {str(err)[:80]})"
    raise StoreError(f"{where}: {problem}: the store is corrupt")


def _margin_rank(check: dict) -> tuple:
    margin = check.get("margin")
    return (VERDICT_ORDER[check["verdict"]], math.inf if margin is None else margin)


def _run_summary(row: dict) -> dict:
    return {"run_id": row["run_id"], "index": row["idx"], "label": row["label"], "scheme": row["scheme"],
            "seed": row["seed"], "point": row["point"], "status": row["status"], "attempts": row["attempts"],
            "failed_step": row["failed_step"], "error": row["error"], "overall": row["overall"],
            "verdicts": row["verdicts"] or {}, "metrics": row["metrics"], "timings": row["timings"] or {},
            "plan_hash": row["plan_hash"], "warnings": row["warnings"] or [],
            "finished_at": row["finished_at"], "variant": (row.get("spec") or {}).get("variant"),
            "covertness": _covertness_design(row.get("plan")),
            "montecarlo_use": _montecarlo_use(row.get("montecarlo"))}


def _montecarlo_use(check_doc: dict | None) -> dict | None:
    """Trials a run's Monte-Carlo check used, its budget, and whether every verdict was decided."""
    if not check_doc or "trials" not in check_doc:
        return None
    used = check_doc["trials"].get("warden")
    sequential = (check_doc.get("statistics") or {}).get("sequential")
    budget = sequential["looks"][-1] if sequential else used
    verdicts = [c.get("verdict") for c in check_doc.get("checks", [])]
    return {"trials": used, "budget": budget, "sequential": bool(sequential),
            "decided": "INCONCLUSIVE" not in verdicts, "overall": check_doc.get("overall")}


def _covertness_design(plan_doc: dict | None) -> dict | None:
    """What a run's plan claims and was designed against (plan 1.1; 1.0 plans: the paper's)."""
    if not plan_doc:
        return None
    sc = plan_doc.get("scenario", {})
    block = plan_doc.get("covertness") or {}
    return {"eps": sc.get("eps"), "criterion": sc.get("covert_criterion", "mean"),
            "outage_max": sc.get("outage_max"), "covert_margin": sc.get("covert_margin", 0.0),
            "certified": bool(block.get("certify"))}


def _cse_relative_to_main_runs(runs: list[dict]) -> None:
    """Each variant run's φ relative to the main run of the same scheme, point and seed (in place)."""
    main = {(r["scheme"], json.dumps(r["point"], sort_keys=True), r["seed"]): r for r in runs if not r["variant"]}
    for r in runs:
        base = main.get((r["scheme"], json.dumps(r["point"], sort_keys=True), r["seed"]))
        ok = (r["variant"] and base and r["metrics"] and base["metrics"] and base["metrics"].get("cse"))
        r["cse_relative"] = r["metrics"]["cse"] / base["metrics"]["cse"] - 1.0 if ok else None


def _verdict_tables(rows: list[dict]) -> tuple[list[dict], list[dict]]:
    """Per report row: how many runs PASS, FAIL, are INCONCLUSIVE or not checked, and the run
    with the smallest margin (the worst case)."""
    table: dict[str, dict] = {}
    worst_cases: dict[str, dict] = {}
    for row in rows:
        for key, verdict in (row["verdicts"] or {}).items():
            table.setdefault(key, {"PASS": 0, "FAIL": 0, "INCONCLUSIVE": 0})[verdict] += 1
        for key, check in run_checks(row):
            best = worst_cases.get(key)
            if best is None or _margin_rank(check) < _margin_rank(best["check"]):
                worst_cases[key] = {"check": check, "row": row}
    verdict_table = []
    for key in sorted(table, key=row_sort_key):
        source, req, warden = parse_row_key(key)
        entry = table[key]
        verdict_table.append({"row": key, "label": row_label(key), "source": source, "requirement": req,
                              "warden": warden, **entry, "not_checked": len(rows) - sum(entry.values())})
    worst_list = []
    for key in sorted(worst_cases, key=row_sort_key):
        check, row = worst_cases[key]["check"], worst_cases[key]["row"]
        worst_list.append({"row": key, "label": row_label(key), "run_id": row["run_id"], "run_label": row["label"],
                           "verdict": check["verdict"], "worst_slot": check.get("worst_slot"),
                           "margin": check.get("margin"),
                           "unit": check.get("margin_unit", check.get("unit")),
                           "check_id": check.get("id"), "message": check.get("message", "")})
    return verdict_table, worst_list


def _provenance(meta: dict, sessions: list[dict], rows: list[dict]) -> dict:
    """The sessions that ran the campaign, its file, seeds, versions, git commit and machine."""
    last = sessions[-1]["provenance"] if sessions else {}
    return {
        "sessions": [{"started_at": s["started_at"], "finished_at": s["finished_at"],
                      "command_line": s["command"], "executor": s["executor"], "workers": s["workers"],
                      "resumed": bool(s["resumed"])} for s in sessions],
        "campaign_text": meta.get("campaign_text", ""),
        "seeds": sorted({r["seed"] for r in rows}),
        "versions": last.get("versions", {}),
        "run_versions": [json.loads(v) for v in
                         sorted({json.dumps(r["versions"], sort_keys=True) for r in rows if r["versions"]})],
        "git": last.get("git", {}),
        "machine": last.get("machine", {}),
    }


def build_report(directory: str | Path) -> tuple[dict, list[dict]]:
    """The report document of a campaign directory, and the store rows it was built from."""
    with CampaignStore.open_dir(directory, must_exist=True) as store:
        meta = store.meta()
        rows = list(store.rows())
        runs = []
        for row in rows:  # a corrupt row is refused first
            with stored_run(store.path, row):
                runs.append(_run_summary(row))
        sessions = store.sessions()
        counts = store.counts()
    verdict_table, worst_list = _verdict_tables(rows)
    overall_counts = {"PASS": 0, "FAIL": 0, "INCONCLUSIVE": 0, "failed_runs": counts["failed"],
                      "unfinished_runs": counts["pending"] + counts["running"]}
    for row in rows:
        if row["status"] == "done" and row["overall"]:
            overall_counts[row["overall"]] += 1
    _cse_relative_to_main_runs(runs)
    doc = {
        "format": REPORT_FORMAT, "version": REPORT_VERSION,
        "generated_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "campaign": {"name": meta.get("campaign_name", ""), "source": meta.get("campaign_source", ""),
                     "hash": meta.get("campaign_hash", ""), "run_count": len(rows),
                     "created_at": meta.get("created_at", "")},
        "status_counts": counts,
        "overall": overall_counts,
        "verdict_table": verdict_table,
        "worst_cases": worst_list,
        "failures": [{"run_id": r["run_id"], "label": r["label"], "failed_step": r["failed_step"],
                      "error": r["error"]} for r in rows if r["status"] == "failed"],
        "runs": runs,
        "provenance": _provenance(meta, sessions, rows),
    }
    REPORT_SCHEMA.validate(doc, "report document", RuntimeError)  # a violation is a bug here
    return doc, rows


def _detail_rows(rows: list[dict], limit: int) -> list[dict]:
    with_plan = [r for r in rows if r.get("plan")]
    if len(with_plan) <= limit:
        return with_plan
    ranked = sorted(with_plan, key=lambda r: (VERDICT_ORDER.get(r["overall"] or "PASS", 2), r["idx"]))
    return sorted(ranked[:limit], key=lambda r: r["idx"])


def _flown_track(flight: dict | None):
    """The flown (x, y) track in m of a flight document's slots, if it has them."""
    slots = (flight or {}).get("slots")
    if isinstance(slots, list) and slots and all(isinstance(e, dict) and isinstance(e.get("flown_xyz"), list)
                                                 for e in slots):
        return [(e["flown_xyz"][0], e["flown_xyz"][1]) for e in slots]
    return None


def _empirical_dep(check_doc: dict | None) -> dict[str, dict[str, list[float]]]:
    """Per-slot Monte-Carlo DEP estimates (with interval) of each covertness check, keyed by warden."""
    out: dict[str, dict[str, list[float]]] = {}
    for check in (check_doc or {}).get("checks", []):
        slots = check.get("slots")
        if check.get("requirement") != "covertness" or not isinstance(slots, list) or not slots:
            continue
        if not all(isinstance(e, dict) and isinstance(e.get("estimate"), (int, float)) for e in slots):
            continue
        series = {"estimate": [float(e["estimate"]) for e in slots]}
        if all(isinstance(e.get("lower"), (int, float)) and isinstance(e.get("upper"), (int, float)) for e in slots):
            series["lower"] = [float(e["lower"]) for e in slots]
            series["upper"] = [float(e["upper"]) for e in slots]
        out[f"Monte Carlo, {check.get('id', check.get('warden', '?'))}"] = series
    return out


def _run_detail(row: dict) -> dict:
    plan = row["plan"]
    checks = [{"source": key.split(":", 1)[0], **c} for key, c in run_checks(row)]
    figures = {"trajectory": plan_figures.trajectory_figure(plan, _flown_track(row.get("flight"))),
               "power": plan_figures.power_figure(plan), "convergence": plan_figures.convergence_figure(plan),
               "dep_margin": plan_figures.dep_margin_figure(plan, _empirical_dep(row.get("montecarlo")))}
    return {"run_id": row["run_id"], "label": row["label"], "overall": row["overall"], "metrics": row["metrics"],
            "checks": sorted(checks, key=lambda c: (VERDICT_ORDER[c["verdict"]], c.get("id", ""))),
            "figures": {name: plan_figures.to_data_uri(fig) for name, fig in figures.items()},
            "timings": row["timings"] or {}, "error": row["error"]}


def _fmt_number(value: Any, digits: int = 4) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        if value == 0:
            return "0"
        if abs(value) >= 1e5 or abs(value) < 1e-3:
            return f"{value:.{digits - 1}e}"
        return f"{value:.{digits}g}"
    return str(value)


def render_html(doc: dict, details: list[dict]) -> str:
    """``report.html`` of a report document and its runs shown in detail (``templates/report.html.j2``)."""
    env = jinja2.Environment(loader=jinja2.PackageLoader("verify", "templates"),
                             autoescape=jinja2.select_autoescape(["html", "j2"]),
                             undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    env.filters["num"] = _fmt_number
    env.filters["short"] = lambda s: (s or "")[:12]
    return env.get_template("report.html.j2").render(report=doc, details=details)


def render_markdown(doc: dict) -> str:
    c = doc["campaign"]
    lines = [f"# Compliance report: campaign '{c['name']}'", "",
             f"{c['run_count']} runs ({doc['status_counts']['done']} done, {doc['status_counts']['failed']} failed, "
             f"{doc['status_counts']['pending'] + doc['status_counts']['running']} unfinished); "
             f"campaign hash `{c['hash'][:12]}`; generated {doc['generated_at']}.", "",
             "## Verdicts (number of runs)", "",
             "| requirement | PASS | FAIL | INCONCLUSIVE | not checked |", "|---|---:|---:|---:|---:|"]
    for r in doc["verdict_table"]:
        lines.append(f"| {r['label']} | {r['PASS']} | {r['FAIL']} | {r['INCONCLUSIVE']} | {r['not_checked']} |")
    lines += ["", "## Worst cases", "", "| requirement | verdict | run | slot | margin | message |",
              "|---|---|---|---:|---:|---|"]
    for w in doc["worst_cases"]:
        unit = f" {w['unit']}" if w.get("unit") else ""
        msg = w["message"].replace("|", "\\|")
        lines.append(f"| {w['label']} | {w['verdict']} | {w['run_label']} | {_fmt_number(w['worst_slot'])} | "
                     f"{_fmt_number(w['margin'])}{unit} | {msg} |")
    lines += ["", "## Covertness design and Monte-Carlo decisions", "",
              "What each run's plan was designed against (it always claims DEP >= 1 - ε), what that "
              "costs in φ against the main run of its scheme, and how many Monte-Carlo trials per slot its "
              "check used (of its budget) and whether every verdict was decided.", "",
              "| run | criterion | margin | φ (bit/s/J) | φ vs main run | MC trials (budget) | decided | overall |",
              "|---|---|---:|---:|---:|---:|---|---|"]
    for r in doc["runs"]:
        cov, mc = r.get("covertness"), r.get("montecarlo_use")
        criterion = "—" if not cov else (cov["criterion"] if cov["criterion"] == "mean"
                                          else f"outage δ = {_fmt_number(cov['outage_max'])}")
        margin = "—" if not cov else _fmt_number(cov["covert_margin"]) + (" (certified)" if cov["certified"] else "")
        cse = _fmt_number(r["metrics"]["cse"]) if r.get("metrics") else "—"
        rel = "—" if r.get("cse_relative") is None else f"{100 * r['cse_relative']:+.2f} %"
        trials = "—" if not mc else f"{mc['trials']:,} ({mc['budget']:,}{', sequential' if mc['sequential'] else ''})"
        decided = "—" if not mc else ("yes" if mc["decided"] else "no")
        lines.append(f"| {r['label']} | {criterion} | {margin} | {cse} | {rel} | {trials} | {decided} | "
                     f"{r['overall'] or '—'} |")
    if doc["failures"]:
        lines += ["", "## Failed runs", "", *(f"- `{f['label']}`: {f['error']}" for f in doc["failures"])]
    prov = doc["provenance"]
    lines += ["", "## Provenance", ""]
    for s in prov["sessions"]:
        lines.append(f"- `{s['command_line']}` ({s['executor']}, started {s['started_at']}"
                     f"{', resumed' if s['resumed'] else ''})")
    git = prov.get("git") or {}
    lines.append(f"- git commit `{git.get('commit')}`{' (with local changes)' if git.get('dirty') else ''}")
    m = prov.get("machine") or {}
    lines.append(f"- machine {m.get('hostname')} ({m.get('platform')}, {m.get('cpu_count')} CPUs)")
    lines.append(f"- seeds {prov['seeds']}")
    lines.append("- versions " + ", ".join(f"{k} {v}" for k, v in prov.get("versions", {}).items()))
    lines += ["", "Full detail with figures: `report.html`; data: `report.json`."]
    return "\n".join(lines) + "\n"


def verify_plan_signatures(directory: str | Path, sign_key: bytes) -> int:
    """Check every stored plan's HMAC signature under ``sign_key``; returns how many were checked.

    Raises :class:`planner.plan.PlanError` (one line naming the run) for the first plan that is
    unsigned, signed with another key, or edited after it was signed.
    """
    from planner.plan import check_integrity

    with CampaignStore.open_dir(directory, must_exist=True) as store:
        rows = [r for r in store.rows() if r.get("plan") is not None]
    for row in rows:
        check_integrity(row["plan"], f"{Path(directory) / 'campaign.sqlite'}: run {row['label']}", sign_key=sign_key)
    return len(rows)


def write_report(directory: str | Path, detail_limit: int = DEFAULT_DETAIL_LIMIT) -> dict[str, Path]:
    """Write ``report.html``, ``report.json`` and ``report.md`` into the campaign directory."""
    directory = Path(directory)
    doc, rows = build_report(directory)
    details = []
    for row in _detail_rows(rows, detail_limit):
        with stored_run(directory / STORE_NAME, row):  # the plan and the flight, as figures read them
            details.append(_run_detail(row))
    doc["detail_runs"] = [d["run_id"] for d in details]
    paths = {"json": directory / "report.json", "html": directory / "report.html", "md": directory / "report.md"}
    for path in paths.values():  # left by a report write that was killed
        remove_stale_temporaries(directory, path.name)
    write_json_atomic(doc, paths["json"])
    write_text_atomic(paths["html"], render_html(doc, details))
    write_text_atomic(paths["md"], render_markdown(doc))
    return paths

