"""``python -m linksim check``: output, exit codes, one-line errors, the default plan."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from montecarlo_fixtures import small_plan_doc  # noqa: F401  (session fixture)

from foundation.io import write_json_atomic
from planner.plan import write_plan
from planner.scenario import DEFAULT
from planner.plan import solve_plan
from linksim.montecarlo import check_document_errors

ROOT = Path(__file__).resolve().parent.parent
EXIT = {"PASS": 0, "FAIL": 1, "INCONCLUSIVE": 3}


def _cli(*args, cwd, timeout=120):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "linksim", "check", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture()
def small_plan_file(small_plan_doc, tmp_path):
    return write_json_atomic(small_plan_doc, tmp_path / "plan.json")


def test_cli_all_wardens_writes_a_valid_document_and_prints_verdicts(small_plan_file, tmp_path):
    proc = _cli(small_plan_file, "--warden", "all", "--trials", "20000", "--workers", "2", "--finite-n", "1,5",
                "-o", "out.json", cwd=tmp_path)
    doc = json.loads((tmp_path / "out.json").read_text())
    assert check_document_errors(doc) == []
    assert proc.returncode == EXIT[doc["overall"]], proc.stderr
    assert [w["name"] for w in doc["wardens"]] == ["paper", "instantaneous", "finite", "finite", "noise-uncertainty"]
    for cid in ("covertness.paper", "covertness.instantaneous", "covertness.finite.n1", "covertness.finite.n5",
                "covertness.noise-uncertainty", "dep_claim", "rate_R1", "rate_R2", "rate_avg"):
        assert any(line.startswith(cid) for line in proc.stdout.splitlines()), cid
    assert f"overall: {doc['overall']}" in proc.stdout
    assert "Traceback" not in proc.stderr


def test_cli_default_output_name_and_fail_exit_code(small_plan_doc, tmp_path):
    from montecarlo_fixtures import r2_claims_without_triangle_correction, with_claims

    bad = with_claims(small_plan_doc, R2_sec=r2_claims_without_triangle_correction(small_plan_doc))
    write_json_atomic(bad, tmp_path / "bad.json")
    proc = _cli("bad.json", "--trials", "5000", "-q", cwd=tmp_path)
    assert proc.returncode == 1
    assert proc.stdout.startswith("FAIL bad.json -> check.json")
    assert json.loads((tmp_path / "check.json").read_text())["overall"] == "FAIL"


@pytest.mark.parametrize("content,needle", [
    ("{not json", "not valid JSON"),
    ('{"format": "covert-relay-plan", "version": "1.0"}', "schema violation"),
    ('{"format": "something-else"}', "'format'"),
])
def test_cli_malformed_plan_is_one_error_line_and_exit_2(tmp_path, content, needle):
    (tmp_path / "plan.json").write_text(content)
    proc = _cli("plan.json", cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and needle in lines[0], proc.stderr
    assert not (tmp_path / "check.json").exists()


def test_cli_schema_invalid_value_and_missing_file(small_plan_doc, tmp_path):
    bad = json.loads(json.dumps(small_plan_doc))
    bad["alpha"] = 2.0
    (tmp_path / "plan.json").write_text(json.dumps(bad))
    proc = _cli("plan.json", cwd=tmp_path)
    assert proc.returncode == 2 and "alpha" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    proc = _cli("missing.json", cwd=tmp_path)
    assert proc.returncode == 2 and "no such plan file" in proc.stderr


@pytest.mark.parametrize("args,needle", [
    (["--confidence", "1.5"], "confidence"),
    (["--warden", "bogus"], "bogus"),
    (["--chunk-size", "1000"], "chunk_size"),
    (["--trials", "0"], "--trials"),
    (["--trials", "5", "--halfwidth", "0.1"], "not allowed"),
    (["--halfwidth", "0.00001"], "max_trials"),
])
def test_cli_bad_settings_are_one_error_line(small_plan_file, tmp_path, args, needle):
    proc = _cli(small_plan_file, *args, cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], proc.stderr


@pytest.mark.timeout(240)
@pytest.mark.filterwarnings("ignore:Solution may be inaccurate")
def test_cli_on_the_default_prop_plan_at_default_settings(tmp_path):
    """Acceptance: the default prop plan, default settings, prints its verdicts; the JSON validates.
    (Its wall time is measured by ``python -m benchmarks.montecarlo``, not asserted here.)"""
    write_plan(solve_plan(DEFAULT, "prop"), tmp_path / "plan.json")
    proc = _cli("plan.json", cwd=tmp_path, timeout=200)
    doc = json.loads((tmp_path / "check.json").read_text())
    assert check_document_errors(doc) == []
    assert proc.returncode == EXIT[doc["overall"]]
    assert doc["trials"]["warden"] == 1_000_000 and doc["plan"]["N1"] == 50
    assert "covertness.paper" in proc.stdout and "overall:" in proc.stdout
    # the prop plan is exactly at its robust covert bound, and the true worst case in the last
    # slots is within 1e-4 of 1 - ε: a million trials cannot decide those slots either way
    assert _check_verdict(doc, "covertness.paper") in ("PASS", "INCONCLUSIVE")
    assert _check_verdict(doc, "rate_R2") == "PASS"


def _check_verdict(doc, cid):
    return next(c["verdict"] for c in doc["checks"] if c["id"] == cid)
