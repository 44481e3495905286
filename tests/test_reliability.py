"""Reliability of every command line: bad input, tampered plans, orphaned workers, locked stores.

The bad-input table runs each command as a user would (a subprocess) and asserts the exit code,
exactly one line on stderr naming the file, key or URL, and that nothing was left behind.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from linksim.montecarlo import check_plan, make_settings
from planner.io import FileError, ensure_writable, json_safe, loads_strict, read_json_file, write_json_atomic
from planner.plan import (PlanError, check_integrity, claim_mismatches, plan_from_dict, plan_to_dict,
                          read_plan_document, seal_plan_document)
from planner.scenario import build_scenario
from planner.solvers.schemes import solve
from verify.campaign_file import CampaignError, campaign_from_text
from verify.store import DirectoryLock, StoreError

REPO = Path(__file__).resolve().parent.parent
PYTHON = sys.executable

ONE_RUN_CAMPAIGN = 'name = "one"\nschemes = ["ben2"]\nseeds = [1]\n\n[scenario]\nN1 = 6\nN2 = 6\n'
HUGE_CAMPAIGN = 'name = "huge"\n[sweep.grid]\n' + "".join(
    f"{key} = [{', '.join(str(v) for v in values)}]\n" for key, values in (
        ("eps", [0.001 * k for k in range(1, 11)]), ("r_W", list(range(1, 11))), ("r_E", list(range(1, 11))),
        ("H", list(range(60, 160, 10))), ("T", list(range(80, 180, 10))),
        ("P_J_max", [0.1 * k for k in range(1, 11)]), ("V_max", list(range(20, 70, 5)))))


@pytest.fixture(scope="module")
def plan_doc() -> dict:
    return plan_to_dict(solve(build_scenario(overrides=("N1=6", "N2=6")), "ben2"))


@pytest.fixture(scope="module")
def inputs(plan_doc, tmp_path_factory) -> Path:
    """Input files of the bad-input table: good ones and every kind of bad one."""
    d = tmp_path_factory.mktemp("inputs")
    write_json_atomic(plan_doc, d / "plan.json")
    (d / "nan_plan.json").write_text(_with_token(plan_doc, ("P_S", 0), "NaN"))
    (d / "inf_plan.json").write_text(_with_token(plan_doc, ("P_S", 0), "1e999"))
    edited = json.loads(json.dumps(plan_doc))
    edited["scenario"]["eps"] = 0.02
    write_json_atomic(edited, d / "edited_plan.json")
    (d / "binary.toml").write_bytes(b"\xff\xfe\x00\x01binary")
    (d / "empty.toml").write_text("")
    (d / "one.toml").write_text(ONE_RUN_CAMPAIGN)
    (d / "huge.toml").write_text(HUGE_CAMPAIGN)
    (d / "corrupt").mkdir()
    (d / "corrupt" / "campaign.sqlite").write_text("not a database")
    (d / "a_dir").mkdir()
    assert _run("linksim", "export-qgc", str(d / "plan.json"), "-o", str(d / "good.plan"), cwd=d).returncode == 0
    qgc = json.loads((d / "good.plan").read_text())
    qgc["mission"]["plannedHomePosition"][0] = 999.0
    (d / "lat999.plan").write_text(json.dumps(qgc))
    (d / "nan.plan").write_text(_with_token(qgc, ("mission", "plannedHomePosition", 0), "NaN"))
    return d


def _with_token(doc: dict, where: tuple, token: str) -> str:
    """``doc`` as JSON text with the number at ``where`` replaced by a bare token (NaN, 1e999)."""
    doc = json.loads(json.dumps(doc))
    parent = doc
    for key in where[:-1]:
        parent = parent[key]
    parent[where[-1]] = "@TOKEN@"
    return json.dumps(doc).replace('"@TOKEN@"', token)


def _run(package: str, *args: str, cwd: Path, timeout: float = 90) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([PYTHON, "-m", package, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env)


#: (command line with {in} for the inputs directory, exit code, what stderr must name)
BAD_INPUTS = [
    ("planner solve --set N1=4 --set N2=4 -o /proc/x.json", 2, "/proc/x.json"),
    ("planner solve --set N1=4 --set N2=4 -o {in}/a_dir", 2, "a_dir: is a directory"),
    ("planner solve --bogus", 2, "--bogus"),
    ("planner solve --max-iterations 0", 2, "--max-iterations"),
    ("planner scenario {in}/binary.toml", 2, "binary.toml: not a scenario file (not UTF-8 text)"),
    ("planner check {in}/nan_plan.json", 2, "'P_S/0' is NaN"),
    ("planner check {in}/inf_plan.json", 2, "'P_S/0' is infinite"),
    ("planner check {in}/edited_plan.json", 2, "plan edited after it was solved"),
    ("planner check {in}/plan.json --sign-key {in}/empty.toml", 2, "empty.toml: a signing key must hold"),
    ("linksim check {in}/nan_plan.json", 2, "'P_S/0' is NaN"),
    ("linksim check {in}/edited_plan.json", 2, "plan edited after it was solved"),
    ("linksim check {in}/plan.json --trials 2000 -o /proc/x.json", 2, "/proc/x.json"),
    ("linksim check {in}/plan.json --workers 10000", 2, "--workers"),
    ("linksim check", 2, "required: PLAN.json"),
    ("linksim fly {in}/nan_plan.json", 2, "'P_S/0' is NaN"),
    ("linksim fly {in}/plan.json -o /proc/x.json", 2, "/proc/x.json"),
    ("linksim fly {in}/plan.json -o {in}/a_dir", 2, "a_dir: is a directory"),
    ("linksim fly {in}/plan.json --tlog /proc/x.tlog", 2, "/proc/x.tlog"),
    ("linksim fly {in}/plan.json --autopilot tcp:127.0.0.1:9 --connect-timeout 2", 3, "tcp:127.0.0.1:9"),
    ("linksim fly {in}/plan.json --autopilot foo:bar --connect-timeout 2", 2, "'foo:bar': unknown form"),
    ("linksim fly {in}/plan.json --autopilot notaurl", 2, "'notaurl': unknown form"),
    ("linksim fly {in}/plan.json --autopilot udpin:127.0.0.1:99999 --connect-timeout 2", 2, "port 0-65535"),
    ("linksim export-qgc {in}/plan.json -o /proc/x.plan", 2, "/proc/x.plan"),
    ("linksim export-qgc {in}/nan_plan.json -o x.plan", 2, "'P_S/0' is NaN"),
    ("linksim import-qgc {in}/nan.plan", 2, "mission/plannedHomePosition/0' is NaN"),
    ("linksim import-qgc {in}/lat999.plan", 2, "latitude 999 is outside"),
    ("linksim import-qgc {in}/good.plan -o /proc/x.json", 2, "/proc/x.json"),
    ("verify campaign {in}/one.toml -o /proc/x", 2, "/proc/x"),
    ("verify campaign {in}/empty.toml -o out", 2, "empty.toml: the campaign file is empty"),
    ("verify campaign {in}/binary.toml -o out", 2, "binary.toml: not a campaign file (not UTF-8 text)"),
    ("verify campaign {in}/huge.toml -o out", 2, "asks for 10,000,000 runs"),
    ("verify campaign {in}/one.toml -o out --executor dask --scheduler tcp://127.0.0.1:9", 2,
     "tcp://127.0.0.1:9"),
    ("verify report {in}/corrupt", 2, "campaign.sqlite: not a usable campaign store"),
    ("verify paper -o /proc/x", 2, "/proc/x: cannot write"),
    ("planner bench --results-dir /proc/x", 2, "/proc/x: cannot write"),
    ("planner bench --baseline {in}/a_dir", 2, "a_dir is not a checkout of this project"),
    ("verify campaign --bogus", 2, "--bogus"),
    ("verify campaign {in}/one.toml -o out --workers 10000", 2, "--workers: 10000 is more than"),
]


@pytest.mark.parametrize("command, code, needle", BAD_INPUTS, ids=[c[0][:60] for c in BAD_INPUTS])
def test_bad_input_is_one_line_and_leaves_nothing(inputs, tmp_path, command, code, needle):
    package, *args = command.format(**{"in": inputs}).split()
    before = sorted(p.name for p in inputs.rglob("*"))
    proc = _run(package, *args, cwd=tmp_path)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == code, proc.stderr
    assert len(lines) == 1, proc.stderr
    assert needle in lines[0], lines[0]
    assert "Traceback" not in proc.stderr
    assert list(tmp_path.iterdir()) == []  # no partial output, no store, no temporary file
    assert sorted(p.name for p in inputs.rglob("*")) == before


def test_a_good_command_passes_the_same_harness(inputs, tmp_path):
    # positive control of the table: the same harness sees a success and its output
    proc = _run("planner", "check", str(inputs / "plan.json"), cwd=tmp_path)
    assert proc.returncode == 0 and proc.stderr == "" and "(sealed)" in proc.stdout


# ------------------------------------------------------------------ strict JSON and the I/O module
def test_strict_reader_names_the_non_finite_key(tmp_path):
    with pytest.raises(FileError, match=r"'a/b/1' is infinite"):
        loads_strict('{"a": {"b": [1, -Infinity]}}', "x.json")
    with pytest.raises(FileError, match=r"'\(top level\)' is NaN"):
        loads_strict("NaN", "x.json")
    assert loads_strict('{"a": [1.5, 2]}', "x.json") == {"a": [1.5, 2]}
    with pytest.raises(FileError, match=r"'x' is infinite"):
        loads_strict('{"x": 1e999}', "x.json")
    (tmp_path / "bin.json").write_bytes(b"\xff\x00")
    with pytest.raises(FileError, match="not UTF-8"):
        read_json_file(tmp_path / "bin.json")


def test_plan_loader_refuses_non_finite_numbers_from_python(plan_doc):
    doc = json.loads(json.dumps(plan_doc))
    doc["metrics"]["claims"]["R1_sec"][1] = float("nan")  # jsonschema's "number" admits it
    with pytest.raises(PlanError, match="'metrics/claims/R1_sec/1' is not a finite number"):
        plan_from_dict(doc, allow_edited=True)


def test_json_safe_and_writability_probe(tmp_path):
    import numpy as np

    assert json_safe({"x": float("nan"), "y": (np.float64(2.0), np.int64(3)), "z": np.array([np.inf])}) == \
        {"x": None, "y": [2.0, 3], "z": [None]}
    assert ensure_writable(tmp_path / "new" / "f.json") == tmp_path / "new" / "f.json"
    assert not (tmp_path / "new").exists()  # the probe creates nothing
    with pytest.raises(FileError, match="is a directory"):
        ensure_writable(tmp_path)
    with pytest.raises(FileError, match="cannot write"):
        write_json_atomic({"a": 1}, "/proc/x.json")
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ tamper evidence
TAMPERS = {
    "covert_cap tripled": lambda d: d["metrics"]["claims"].__setitem__(
        "covert_cap", [3 * v for v in d["metrics"]["claims"]["covert_cap"]]),
    "energy_paper halved": lambda d: d["metrics"].__setitem__("energy_paper", d["metrics"]["energy_paper"] / 2),
    "scheme relabelled": lambda d: d.__setitem__("scheme", "prop"),
    "eps loosened": lambda d: d["scenario"].__setitem__("eps", 0.02),
    "hash stripped to 1.0": lambda d: (d.pop("integrity"), d.__setitem__("version", "1.0")),
}


@pytest.mark.parametrize("name", TAMPERS)
def test_every_edit_is_refused_on_load(plan_doc, tmp_path, name):
    doc = json.loads(json.dumps(plan_doc))
    assert check_integrity(doc) == "sealed"
    TAMPERS[name](doc)
    path = write_json_atomic(doc, tmp_path / "p.json")
    with pytest.raises(PlanError, match="edited after it was solved|no content hash"):
        read_plan_document(path)
    with pytest.raises(PlanError, match="edited after it was solved|no content hash"):
        check_plan(doc, make_settings(trials=1000, progress=False))
    # a tester may still look at it; the check document then says what it checked
    result = check_plan(doc, make_settings(trials=1000, progress=False), allow_edited=True)
    assert result["plan"]["integrity"] in ("edited", "unsealed")


def test_planner_check_rederives_covert_cap_and_energy_paper(plan_doc):
    for key in ("covert_cap tripled", "energy_paper halved"):
        doc = json.loads(json.dumps(plan_doc))
        TAMPERS[key](doc)
        field = "covert_cap" if "covert" in key else "energy_paper"
        assert any(field in line for line in claim_mismatches(doc)), key
    assert claim_mismatches(plan_doc) == []  # the negative control: the untouched plan matches


def test_signature_proves_origin(plan_doc, tmp_path):
    key, other = b"k" * 32, b"o" * 32
    signed = seal_plan_document(plan_doc, key)
    assert check_integrity(signed, sign_key=key) == "signed"
    assert check_integrity(signed) == "sealed"  # without the key only the hash is verified
    with pytest.raises(PlanError, match="signature does not match"):
        plan_from_dict(signed, sign_key=other)
    with pytest.raises(PlanError, match="not signed"):
        plan_from_dict(plan_doc, sign_key=key)
    forged = json.loads(json.dumps(signed))
    forged["scenario"]["eps"] = 0.02
    forged = {**seal_plan_document(forged), "integrity": {**seal_plan_document(forged)["integrity"],
                                                          "hmac_sha256": signed["integrity"]["hmac_sha256"]}}
    with pytest.raises(PlanError, match="signature does not match"):  # re-hashed, but not re-signable
        plan_from_dict(forged, sign_key=key)
    # the command lines: solve signs, check verifies with the right key and refuses another
    (tmp_path / "k1").write_bytes(key)
    (tmp_path / "k2").write_bytes(other)
    assert _run("planner", "solve", "--set", "N1=4", "--set", "N2=4", "--scheme", "ben2", "--sign-key", "k1",
                "-o", "s.json", cwd=tmp_path).returncode == 0
    ok = _run("planner", "check", "s.json", "--sign-key", "k1", cwd=tmp_path)
    assert ok.returncode == 0 and "(signed)" in ok.stdout
    bad = _run("linksim", "check", "s.json", "--sign-key", "k2", cwd=tmp_path)
    assert bad.returncode == 2 and "signature does not match" in bad.stderr


# ------------------------------------------------------------------ campaign size
def test_campaign_size_is_computed_before_runs_are_listed():
    start = time.monotonic()
    with pytest.raises(CampaignError, match="asks for 10,000,000 runs"):
        campaign_from_text(HUGE_CAMPAIGN, "huge.toml")
    assert time.monotonic() - start < 5
    twelve = ONE_RUN_CAMPAIGN.replace('schemes = ["ben2"]', 'schemes = ["ben2", "ben1"]') + \
        "[sweep.grid]\neps = [0.005, 0.01, 0.02]\nr_W = [10, 15]\n"
    with pytest.raises(CampaignError, match="asks for 12 runs"):
        campaign_from_text(twelve, "c.toml", max_runs=10)
    assert len(campaign_from_text(twelve, "c.toml", max_runs=12).runs()) == 12


# ------------------------------------------------------------------ process hygiene
def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_check_workers_die_with_their_parent(inputs, tmp_path, sig):
    proc = subprocess.Popen([PYTHON, "-m", "linksim", "check", str(inputs / "plan.json"), "--workers", "2",
                             "--trials", "50000000", "-q"], cwd=tmp_path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        workers = []
        while len(workers) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
            workers = _children(proc.pid)
        assert len(workers) >= 2, "the check never started its two workers"
        os.kill(proc.pid, sig)
        proc.wait(timeout=10)
        time.sleep(2.0)
        assert [w for w in workers if _alive(w)] == []
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        for w in _children(proc.pid):
            os.kill(w, signal.SIGKILL)


def test_second_campaign_writer_is_refused_with_the_holders_pid(inputs, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen([PYTHON, "-c", "import sys, time; from verify.store import DirectoryLock; "
                               "lock = DirectoryLock(sys.argv[1]).acquire(); print('locked', flush=True); time.sleep(60)",
                               str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        proc = _run("verify", "campaign", str(inputs / "one.toml"), "--resume", "-o", str(out), cwd=tmp_path)
        assert proc.returncode == 2
        assert proc.stderr.strip().splitlines() == [
            f"error: {out}: in use by another campaign process (PID {holder.pid}); wait for it to finish or "
            f"stop it first"]
        assert sorted(p.name for p in out.iterdir()) == ["campaign.lock"]  # no store was touched
        with pytest.raises(StoreError, match=f"PID {holder.pid}"):
            DirectoryLock(out).acquire()
    finally:
        holder.kill()
        holder.wait(timeout=10)
    DirectoryLock(out).acquire().release()  # the kernel released the dead holder's lock


def test_signed_campaign_and_report_temporaries(tmp_path):
    out = tmp_path / "c"
    (tmp_path / "one.toml").write_text(ONE_RUN_CAMPAIGN)
    (tmp_path / "k1").write_bytes(b"1" * 32)
    (tmp_path / "k2").write_bytes(b"2" * 32)
    run = _run("verify", "campaign", "one.toml", "-o", str(out), "--no-progress", "--no-report",
               "--sign-key", "k1", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    (out / ".report.html.12345.tmp").write_text("")  # what a kill during the write leaves
    wrong = _run("verify", "report", str(out), "--sign-key", "k2", cwd=tmp_path)
    assert wrong.returncode == 2 and len(wrong.stderr.strip().splitlines()) == 1
    assert "run " in wrong.stderr and "signature does not match" in wrong.stderr
    rep = _run("verify", "report", str(out), "--sign-key", "k1", cwd=tmp_path)
    assert rep.returncode == 0, rep.stderr
    assert "1 stored plan(s) signed with the given key" in rep.stdout
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == []
    assert {"report.html", "report.json", "report.md"} <= {p.name for p in out.iterdir()}
