"""What the benchmarks share: where the repository and its committed results are, and how a
benchmark writes its result (a JSON document and its Markdown rendering side by side)."""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path

from foundation.io import write_text_atomic

#: The repository's root: results paths are anchored here, not at the working directory.
ROOT = Path(__file__).resolve().parents[1]
#: Where the committed benchmark results live.
RESULTS = ROOT / "benchmarks" / "results"


def write_result(directory: Path, stem: str, doc: dict, markdown: str, indent: int = 1) -> None:
    """Write ``stem.json`` (``doc`` indented by ``indent``) and ``stem.md`` (``markdown``) into
    ``directory``, made if missing."""
    directory.mkdir(parents=True, exist_ok=True)
    write_text_atomic(directory / f"{stem}.json", json.dumps(doc, indent=indent) + "\n", "benchmark result")
    write_text_atomic(directory / f"{stem}.md", markdown, "benchmark result")


def json_with_token(doc, where: tuple, token: str) -> str:
    """``doc`` as JSON text with the value at ``where`` (a path of keys and indices) replaced by
    a bare token no JSON writer would produce (NaN, 1e999, a 5000-digit integer): the hostile
    inputs of the reliability tests and of :mod:`benchmarks.hostile_probe`."""
    doc = json.loads(json.dumps(doc))
    parent = doc
    for key in where[:-1]:
        parent = parent[key]
    parent[where[-1]] = "@TOKEN@"
    return json.dumps(doc).replace('"@TOKEN@"', token)


def machine() -> dict:
    """The machine a benchmark runs on, as its result records it: platform, Python version, CPUs
    and the 1-minute load average at the start."""
    return {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count(),
            "load_start": os.getloadavg()[0]}


def machine_sentence(m: dict) -> str:
    """The results header's words on the machine ``m`` (:func:`machine`): its cores are shared
    with other jobs, so its load is part of every wall time."""
    return (f"{m['platform']}, Python {m['python']}, {m['cpus']} CPUs shared with other jobs, load average "
            f"at the start {m['load_start']:.2f}")


def warden_trial_slots(check_doc: dict) -> int:
    """The warden trial-slots of a ``covert-relay-check`` document: warden trials per slot x N1,
    one trial of the warden in one phase-1 slot (each is simulated at both placements of every
    warden model asked for, and the rate jobs run beside them: the document's ``samples`` counts
    all of that). The unit of the verifier's speed: per core = warden trial-slots / (wall time of
    the whole command x worker processes)."""
    return int(check_doc["trials"]["warden"]) * int(check_doc["plan"]["N1"])
