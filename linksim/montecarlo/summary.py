"""The terminal summary of a check document (text only; no computation)."""

from __future__ import annotations


def _fmt_margin(check: dict) -> str:
    m = check.get("margin")
    if m is None:
        return "-"
    if check["requirement"] in ("covertness", "dep_claim", "covert_outage"):
        return f"{m:+.2e}"
    return f"{m:+.4g} bit/s"


def summary_lines(doc: dict, wall_time: float | None = None) -> list[str]:
    """A table of checks (id, verdict, worst slot, margin) and the overall verdict."""
    t = doc["trials"]
    head = (f"plan {doc['plan']['source']} ({doc['plan']['scheme']}, N1 = {doc['plan']['N1']}, "
            f"N2 = {doc['plan']['N2']}, sha256 {doc['plan']['hash'][:12]}), seed {doc['seed']}, "
            f"confidence {doc['confidence']:g}")
    trials = (f"trials per slot: warden {t['warden']:,}, R1 {t['rate_R1']:,}, R2 {t['rate_R2']:,} "
              f"({t['rule']}); {doc['samples']:,} samples")
    if wall_time is not None:
        trials += f" in {wall_time:.1f} s"
    rows = [("check", "verdict", "slot", "margin")]
    for c in doc["checks"]:
        slot = "-" if c["worst_slot"] is None else str(c["worst_slot"])
        rows.append((c["id"], c["verdict"], slot, _fmt_margin(c)))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    rows.insert(1, tuple("-" * w for w in widths))  # the rule under the header
    table = ["  ".join(cell.ljust(w) for cell, w in zip(r, widths)).rstrip() for r in rows]
    messages = [f"{c['id']}: {c['message']}" for c in doc["checks"]]
    return [head, trials, "", *table, "", *messages, "", f"overall: {doc['overall']}"]
