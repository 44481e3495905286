"""Reliability of every command line: bad input, tampered plans, orphaned workers, locked stores.

The bad-input tables run each command as a user would (a subprocess) and assert the exit code,
exactly one line on stderr naming the file, key or URL, and that nothing was left behind; the
hostile-input table also bounds each case in time (a FIFO or /dev/zero must not hang a command).
Every case is a negative control: the command misbehaved on it before the behaviour it guards
(a traceback, a hang, a replaced file, an ignored value).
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

from benchmarks.common import json_with_token
from linksim.montecarlo import check_plan, make_settings
from foundation.io import FileError, ensure_writable, json_safe, read_json_file, write_json_atomic
from foundation.strict_parsing import loads_strict
from planner.plan import (PlanError, check_integrity, claim_mismatches, plan_from_dict, plan_to_dict,
                          read_plan_document, seal_plan_document)
from planner.scenario import build_scenario
from planner.plan import solve_plan
from verify.campaign.model import CampaignError
from verify.campaign.parsing import campaign_from_text
from verify.store import DirectoryLock, StoreError
from tests.mavlink_fixtures import load_factor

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
    return plan_to_dict(solve_plan(build_scenario(overrides=("N1=6", "N2=6")), "ben2"))


@pytest.fixture(scope="module")
def inputs(plan_doc, tmp_path_factory) -> Path:
    """Input files of the bad-input table: good ones and every kind of bad one."""
    d = tmp_path_factory.mktemp("inputs")
    write_json_atomic(plan_doc, d / "plan.json")
    (d / "nan_plan.json").write_text(json_with_token(plan_doc, ("P_S", 0), "NaN"))
    (d / "inf_plan.json").write_text(json_with_token(plan_doc, ("P_S", 0), "1e999"))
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
    _hostile_inputs(d, plan_doc)
    assert _run("linksim", "export-qgc", str(d / "plan.json"), "-o", str(d / "good.plan"), cwd=d).returncode == 0
    qgc = json.loads((d / "good.plan").read_text())
    qgc["mission"]["plannedHomePosition"][0] = 999.0
    (d / "lat999.plan").write_text(json.dumps(qgc))
    (d / "nan.plan").write_text(json_with_token(qgc, ("mission", "plannedHomePosition", 0), "NaN"))
    (d / "bigint.plan").write_text(json_with_token(qgc, ("mission", "plannedHomePosition", 0), "9" * 5000))
    qgc = json.loads((d / "good.plan").read_text())
    qgc["mission"]["items"][3]["command"] = 31337
    (d / "unknown_command.plan").write_text(json.dumps(qgc))
    return d


def _hostile_inputs(d: Path, plan_doc: dict) -> None:
    """The files of the hostile-input table (see HOSTILE_INPUTS)."""
    os.mkfifo(d / "fifo")
    (d / "regfile").write_text("a regular file, not a directory\n")
    (d / "s.toml").write_text("eps = 0.01\nN1 = 4\nN2 = 4\n")
    (d / "bigint.toml").write_text(f"N1 = {'9' * 5000}\n")
    (d / "int65.toml").write_text("N1 = 99999999999999999999\n")
    (d / "deep.toml").write_text("x = " + "[" * 100_000 + "]" * 100_000 + "\n")
    text = json.dumps(plan_doc)
    (d / "dup_plan.json").write_text(text.replace('"alpha": ', '"alpha": 0.5, "alpha": ', 1))
    (d / "bigint_plan.json").write_text(json_with_token(plan_doc, ("P_S", 0), "9" * 5000))
    huge = json.loads(text)
    huge["waypoints"] = [[0, 0]] * 1_000_001
    (d / "huge_plan.json").write_text(json.dumps(huge, separators=(",", ":")))
    (d / "evil.toml").write_text(ONE_RUN_CAMPAIGN.replace('name = "one"', 'name = "../../etc/x"'))
    (d / "absolute.toml").write_text(ONE_RUN_CAMPAIGN.replace('name = "one"', 'name = "/tmp/x"'))
    (d / "mc64.toml").write_text(ONE_RUN_CAMPAIGN + "\n[montecarlo]\ntrials = 1000\nworkers = 64\n")
    (d / "user_dir").mkdir()
    (d / "user_dir" / "report.md").write_text("the user's own report\n")
    _store_without(d / "no_runs_table", "DROP TABLE runs")
    _store_without(d / "corrupt_row", "UPDATE runs SET metrics = '[1, 2'")
    _store_without(d / "metrics_without_cse", """UPDATE runs SET metrics = '{"rate_avg": 1.0}'""")
    _store_without(d / "unknown_verdict", """UPDATE runs SET verdicts = '{"planner:speed": "MAYBE"}'""")


def _store_without(directory: Path, statement: str) -> None:
    """A campaign store of ONE_RUN_CAMPAIGN (runs listed, none run) damaged by ``statement``."""
    import sqlite3

    from verify.store import CampaignStore

    campaign = campaign_from_text(ONE_RUN_CAMPAIGN, "one.toml")
    with CampaignStore.open_dir(directory) as store:
        store.initialize(campaign, campaign.runs())
    conn = sqlite3.connect(directory / "campaign.sqlite")
    conn.execute(statement)
    conn.commit()
    conn.close()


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
    ("linksim fly {in}/plan.json -o f.json --tlog /dev/full", 2, "/dev/full: cannot write (No space left"),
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
    ("verify campaign --bogus", 2, "--bogus"),
    ("verify campaign {in}/one.toml -o out --workers 10000", 2, "--workers: 10000 is more than"),
]


@pytest.mark.parametrize("command, code, needle", BAD_INPUTS, ids=[c[0][:60] for c in BAD_INPUTS])
def test_bad_input_is_one_line_and_leaves_nothing(inputs, tmp_path, command, code, needle):
    package, *args = command.format(**{"in": inputs}).split()
    before = sorted(p.name for p in inputs.rglob("*"))
    _assert_refused_in_one_line(_run(package, *args, cwd=tmp_path), code, needle, tmp_path)
    assert sorted(p.name for p in inputs.rglob("*")) == before


def _assert_refused_in_one_line(proc: subprocess.CompletedProcess, code: int, needle: str, cwd: Path) -> None:
    """The command exited with ``code`` and one stderr line naming ``needle``, no traceback, and
    wrote nothing in its working directory (no partial output, no store, no temporary file)."""
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == code, proc.stderr
    assert len(lines) == 1, proc.stderr
    assert needle in lines[0], lines[0]
    assert "Traceback" not in proc.stderr
    assert list(cwd.iterdir()) == []


SOLVE = "planner solve --set N1=4 --set N2=4 --scheme ben2"
LONG_NAME = "x" * 256

#: (command line, what stderr must name): each case once crashed, hung, replaced or wrote the
#: wrong file, or ignored the value; now it is refused as bad input (exit 2) in one line, and
#: nothing changed.
HOSTILE_INPUTS = [
    # outputs: never replace a special file, never write over an input, never a wrong name
    (f"{SOLVE} -o {{in}}/fifo", "fifo: is a named pipe (FIFO), not a regular file"),
    (f"{SOLVE} -o {{in}}/new_dir/", "ends with '/'"),
    (f"{SOLVE} -o {LONG_NAME}", "the file name is longer than the file system allows"),
    ("planner solve {in}/s.toml -o {in}/s.toml", "s.toml: is also the scenario file of this command"),
    ("linksim check {in}/plan.json --trials 2000 -o {in}/plan.json", "plan.json: is also the plan file"),
    ("linksim fly {in}/plan.json -o f.json --tlog f.json", "f.json: is also the flight document"),
    ("linksim export-qgc {in}/plan.json -o {in}/regfile/x.plan", "regfile is not a directory"),
    ("linksim export-qgc {in}/plan.json -o {in}/plan.json", "is also the plan file"),
    ("linksim import-qgc {in}/good.plan -o {in}/good.plan", "is also the QGroundControl plan"),
    ("verify campaign {in}/evil.toml", "name: '../../etc/x' must be a plain name"),
    ("verify campaign {in}/absolute.toml", "name: '/tmp/x' must be a plain name"),
    (f"verify campaign {{in}}/one.toml -o {'d' * 300}", "the directory name is longer than the file system"),
    ("linksim autopilot --plan {in}/plan.json --events {in}/plan.json", "plan.json: is also the plan file"),
    ("verify campaign {in}/one.toml -o {in}/user_dir", "user_dir: not empty and not a campaign directory"),
    ("verify certainty -o /proc/x", "/proc/x: cannot write the price-of-certainty report"),
    # inputs: regular files only (no hang), strict JSON and TOML, capped sizes
    ("planner check {in}/fifo", "fifo: is a named pipe (FIFO); a plan file must be a regular file"),
    ("linksim check {in}/fifo", "fifo: is a named pipe (FIFO)"),
    ("planner scenario {in}/fifo", "fifo: is a named pipe (FIFO); a scenario file must be"),
    ("planner check {in}/plan.json --sign-key {in}/fifo", "a key file must be a regular file"),
    ("linksim autopilot --signing-key {in}/fifo", "fifo: is a named pipe (FIFO); a signing key file must be a "
                                                   "regular file"),
    ("linksim fly {in}/plan.json --signing-key /dev/zero", "/dev/zero: is a character device; a signing key file"),
    ("planner check /dev/zero", "/dev/zero: is a character device; a plan file must be a regular file"),
    ("linksim check /dev/zero --sign-key /dev/zero", "/dev/zero: is a character device"),
    ("planner check {in}/dup_plan.json", "'alpha' is given more than once in one object"),
    ("linksim check {in}/dup_plan.json", "'alpha' is given more than once"),
    ("planner check {in}/bigint_plan.json", "'P_S/0' is infinite (Infinity, or a number too large"),
    ("linksim check {in}/bigint_plan.json", "'P_S/0' is infinite"),
    ("linksim export-qgc {in}/bigint_plan.json -o x.plan", "'P_S/0' is infinite"),
    ("linksim import-qgc {in}/bigint.plan", "'mission/plannedHomePosition/0' is infinite"),
    ("planner check {in}/huge_plan.json", "'waypoints' has 1,000,001 entries; a plan has at most 2,001"),
    ("planner scenario {in}/bigint.toml", "bigint.toml: not valid TOML (an integer of thousands of digits"),
    ("planner scenario {in}/int65.toml", "key 'N1': integer out of range (TOML integers are 64-bit)"),
    ("planner scenario {in}/deep.toml", "deep.toml: not valid TOML (nested too deeply)"),
    ("verify campaign {in}/deep.toml", "deep.toml: not valid TOML (nested too deeply)"),
    # validation matches the solver: refused before any solve, the key named
    (f"{SOLVE} --set sigma2_dB=4000", "key 'sigma2_dB': must lie in [-300, 300] dB, got 4000"),
    (f"{SOLVE} --set sigma2_dB=1e10", "key 'sigma2_dB': must lie in [-300, 300] dB"),
    (f"{SOLVE} --set T=1e308", "key 'T': must be <= 100000"),
    (f"{SOLVE} --set q_F=0,350", "q_F: the final position must differ from the initial one"),
    (f"{SOLVE} --set eta=1000", "key 'eta': must be <= 10"),
    (f"{SOLVE} --set U_tip=1e300", "key 'U_tip': must be <= 1000"),
    (f"{SOLVE} --set a_max=1e-300", "key 'a_max': must be >= 0.01"),
    (f"{SOLVE} --set q_W=1e300,0", "key 'q_W': coordinates must lie within"),
    ("planner solve --set N1=100000", "key 'N1': must be <= 1000, got 100000"),
    (f"planner solve --set N1={'9' * 5000}", "--set 'N1': an integer of 5000 digits is out of range"),
    ("planner solve --certify 99999999999999999999999", "--certify: trials must lie in 1..1,000,000,000,000"),
    ("planner solve --T-range 50 100", "--T-range: only used with --optimize-T"),
    ("linksim check {in}/plan.json --trials 99999999999999999999", "setting 'trials': 99,999,999,999,999,999,999 "
     "is more than max_trials"),
    ("linksim check {in}/plan.json --rho-dB 1e308", "setting 'rho_dB': must be <= 100 dB"),
    ("verify campaign {in}/mc64.toml -o out", "[montecarlo] workers: 64 is more than this machine's"),
    ("verify certainty --workers 64", "--workers: 64 is more than this machine's"),
    ("linksim check {in}/plan.json --halfwidth 1e-300", "setting 'halfwidth': must lie in [1e-06, 0.5)"),
    ("linksim check {in}/plan.json --warden finite --finite-n 99999999999999999999",
     "setting 'finite_samples': sample counts must be <= 1e+09"),
    ("linksim fly {in}/plan.json --gps-noise 1e308", "gps_noise_h_m: at most 1000"),
    ("linksim fly {in}/plan.json --vehicle-accel 1e308", "vehicle_accel_mps2: at most 1000"),
    ("linksim autopilot --v-max 1e308", "v_max must be at most 1000"),
    ("linksim autopilot --takeoff-alt 1e308", "'takeoff_alt' must be at most 10000 m"),
    ("linksim autopilot --events {in}/fifo", "fifo: is a named pipe (FIFO), not a regular file; cannot write the "
     "event log there"),
    ("linksim autopilot --wind 1e308,1e308", "wind: at most 70 m/s"),
    ("linksim autopilot --gust 1e9", "gust_std must be at most 30 m/s"),
    ("linksim fly {in}/plan.json --speedup 1e9", "speedup: our mock runs at most 10000 times real time"),
    ("linksim import-qgc {in}/unknown_command.plan", "item 3: command 31337 (unknown to MAVLink) is not one"),
    ("linksim export-waypoints {in}/plan.json -o w.waypoints --fence-output /dev/full",
     "/dev/full: cannot write (No space left on device)"),  # and no mission file left without its fence
    ("verify report {in}/no_runs_table", "table 'runs' is missing: not a usable campaign store"),
    ("verify report {in}/corrupt_row", "column 'metrics' is not valid JSON: the store is corrupt"),
    ("verify report {in}/metrics_without_cse", "campaign.sqlite: run "),
    ("verify report {in}/metrics_without_cse", "column 'metrics' lacks the number 'cse': the store is corrupt"),
    ("verify report {in}/unknown_verdict", "column 'verdicts' gives 'MAYBE' for 'planner:speed', not a verdict"),
]


@pytest.mark.parametrize("command, needle", HOSTILE_INPUTS, ids=[c[0][:60] for c in HOSTILE_INPUTS])
def test_hostile_input_is_one_line_bounded_and_changes_nothing(inputs, tmp_path, command, needle):
    package, *args = command.format(**{"in": inputs}).split()
    before = _snapshot(inputs)
    bound = 10 * load_factor()  # 10 s on an idle machine, scaled by how starved this one is now
    proc = _run(package, *args, cwd=tmp_path, timeout=bound)  # a hang fails here
    _assert_refused_in_one_line(proc, 2, needle, tmp_path)
    assert _snapshot(inputs) == before  # nothing replaced, written or left behind among the inputs


def _snapshot(directory: Path) -> dict:
    """Kind, size and modification time of every file below ``directory`` (directories: kind
    only; SQLite touches a store's directory when it opens and closes its journal)."""
    out = {}
    for p in directory.rglob("*"):
        info = p.lstat()
        out[p.relative_to(directory)] = (info.st_mode,) if p.is_dir() else (info.st_mode, info.st_size,
                                                                             info.st_mtime_ns)
    return out


EMPTY_OUTPUTS = {
    "import-qgc -o ''": (("linksim", "import-qgc", "{in}/good.plan", "-o", ""), "the schedule: an empty path"),
    "export-waypoints --fence-output ''": (("linksim", "export-waypoints", "{in}/plan.json", "-o", "w.waypoints",
                                            "--fence-output", ""), "the fence file: an empty path"),
    "campaign -o ''": (("verify", "campaign", "{in}/one.toml", "-o", ""), "the campaign directory: an empty path"),
}


@pytest.mark.parametrize("name", EMPTY_OUTPUTS)
def test_an_empty_output_path_is_refused_not_taken_as_absent(inputs, tmp_path, name):
    argv, needle = EMPTY_OUTPUTS[name]
    package, *args = (a.format(**{"in": inputs}) for a in argv)
    proc = _run(package, *args, cwd=tmp_path)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and needle in lines[0], proc.stderr
    assert list(tmp_path.iterdir()) == []  # not the default output, not the current directory


def test_a_good_command_passes_the_same_harness(inputs, tmp_path):
    # positive control of the table: the same harness sees a success and its output
    proc = _run("planner", "check", str(inputs / "plan.json"), cwd=tmp_path)
    assert proc.returncode == 0 and proc.stderr == "" and "(sealed)" in proc.stdout


# ------------------------------------------------------------------ strict JSON and the I/O module
def test_strict_reader_names_the_non_finite_key(tmp_path):
    with pytest.raises(ValueError, match=r"'a/b/1' is infinite"):
        loads_strict('{"a": {"b": [1, -Infinity]}}', "x.json")
    with pytest.raises(ValueError, match=r"'\(top level\)' is NaN"):
        loads_strict("NaN", "x.json")
    assert loads_strict('{"a": [1.5, 2]}', "x.json") == {"a": [1.5, 2]}
    with pytest.raises(ValueError, match=r"'x' is infinite"):
        loads_strict('{"x": 1e999}', "x.json")
    (tmp_path / "bin.json").write_bytes(b"\xff\x00")
    with pytest.raises(FileError, match="not UTF-8"):
        read_json_file(tmp_path / "bin.json")
    with pytest.raises(ValueError, match=r"'a/1/k' is given more than once"):
        loads_strict('{"a": [0, {"k": 1, "k": 2}]}', "x.json")
    with pytest.raises(ValueError, match=r"'n' is infinite"):
        loads_strict('{"n": -' + "9" * 400 + "}", "x.json")
    assert loads_strict('{"n": ' + "9" * 300 + "}", "x.json")["n"] == int("9" * 300)  # fits a float
    (tmp_path / "big.json").write_text("[" + "0," * 600_000 + "0]")
    with pytest.raises(FileError, match="larger than the 1,048,576 bytes a scenario file may have"):
        read_json_file(tmp_path / "big.json", what="scenario file")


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


def _device_copy(path: Path, major: int, minor: int) -> Path | None:
    """A character device node like /dev/null (1, 3) or /dev/full (1, 7), where we may make one."""
    import stat

    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(major, minor))
    except (PermissionError, OSError):
        return None
    return path


def test_devices_are_written_into_never_replaced(tmp_path):
    import stat

    null, full = _device_copy(tmp_path / "null", 1, 3), _device_copy(tmp_path / "full", 1, 7)
    if null is None or full is None:
        pytest.skip("cannot create device nodes here (not root)")
    ok = _run("planner", *SOLVE.split()[1:], "-o", str(null), cwd=tmp_path, timeout=60)
    assert ok.returncode == 0, ok.stderr
    assert stat.S_ISCHR(null.lstat().st_mode)  # the node is still a device, not a plan file
    bad = _run("planner", *SOLVE.split()[1:], "-o", str(full), cwd=tmp_path, timeout=60)
    assert bad.returncode == 2 and bad.stderr.strip().splitlines() == [
        f"error: {full}: cannot write (No space left on device)"]
    assert stat.S_ISCHR(full.lstat().st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["full", "null"]


def test_symlinks_are_followed_and_long_names_work(tmp_path):
    target = tmp_path / "target.json"
    target.write_text("{}\n")
    (tmp_path / "link.json").symlink_to(target)
    write_json_atomic({"a": 1}, tmp_path / "link.json")
    assert (tmp_path / "link.json").is_symlink() and json.loads(target.read_text()) == {"a": 1}
    name = "y" * 250 + ".json"  # 255 bytes: the most a name may have; its temporary fits too
    proc = _run("planner", *SOLVE.split()[1:], "-o", name, cwd=tmp_path, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.json", "target.json", name]
    assert read_json_file(tmp_path / name)["format"] == "covert-relay-plan"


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


def _has_socket(pid: int) -> bool:
    try:
        return any(os.readlink(fd).startswith("socket:") for fd in Path(f"/proc/{pid}/fd").iterdir())
    except OSError:
        return False


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _start_with_children(argv: list[str], count: int, cwd: Path, timeout: float = 60) -> tuple:
    """Start a command line and wait until it has ``count`` child processes; (process, children)."""
    proc = subprocess.Popen([PYTHON, "-m", *argv], cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + timeout
    children: list[int] = []
    while len(children) < count and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
        children = _children(proc.pid)
    if len(children) < count:
        proc.kill()
        proc.wait(timeout=10)
        pytest.fail(f"{' '.join(argv[:2])} never started {count} child process(es): {proc.stderr.read()}")
    return proc, children


def _stop_and_reap(proc: subprocess.Popen, sig: int, children: list[int]) -> tuple[int, str]:
    """Send ``sig``, wait for the command (bounded); (exit code, stderr). Kills what survives."""
    try:
        os.kill(proc.pid, sig)
        _, err = proc.communicate(timeout=20)
        deadline = time.monotonic() + 5
        while any(_alive(c) for c in children) and time.monotonic() < deadline:
            time.sleep(0.1)
        return proc.returncode, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        for c in children:
            if _alive(c):
                os.kill(c, signal.SIGKILL)


#: Commands with a worker pool (or their own mock): what to start and how many children to await.
POOLED = {
    "linksim check": (["linksim", "check", "{plan}", "--workers", "2", "--trials", "50000000", "-q"], 2),
    "planner solve": (["planner", "solve", "--workers", "2", "-o", "p.json"], 2),
    "linksim fly": (["linksim", "fly", "{plan}", "-o", "f.json", "--tlog", "f.tlog"], 1),
}


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
@pytest.mark.parametrize("command", POOLED)
def test_workers_and_mocks_die_with_their_parent(inputs, tmp_path, command, sig):
    argv, count = POOLED[command]
    proc, children = _start_with_children([a.format(plan=inputs / "plan.json") for a in argv], count, tmp_path)
    code, err = _stop_and_reap(proc, sig, children)
    assert [c for c in children if _alive(c)] == []  # no worker, no mock left on its port
    if sig == signal.SIGTERM:  # unwound like Ctrl-C: one line, its own exit code, no output
        assert code == 143 and err.strip().splitlines() == ["terminated (SIGTERM)"], err
        assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_killed_speed_benchmark_leaves_no_timed_solve(tmp_path):
    proc, children = _start_with_children(["benchmarks.planner_speed", "--sizes", "8", "--repeats", "1",
                                           "--results-dir", str(tmp_path / "b")], 1, REPO)  # its timed solve
    _stop_and_reap(proc, signal.SIGKILL, children)
    assert [c for c in children if _alive(c)] == []


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_fly_says_how_its_own_mock_died_and_leaves_nothing(inputs, tmp_path):
    argv, count = POOLED["linksim fly"]
    proc, (mock,) = _start_with_children([a.format(plan=inputs / "plan.json") for a in argv], count, tmp_path)
    deadline = time.monotonic() + 60
    while not _has_socket(mock) and time.monotonic() < deadline:  # the mock has opened its link
        time.sleep(0.1)
    time.sleep(1.0)
    os.kill(mock, signal.SIGKILL)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 3, err
    assert err.strip().splitlines() == [err.strip()] and "the mock autopilot was killed by SIGKILL" in err, err
    assert list(tmp_path.iterdir()) == []  # neither a document nor a partial .tlog


def test_sigterm_to_a_campaign_leaves_no_worker_and_no_warning(tmp_path):
    (tmp_path / "t.toml").write_text('name = "t"\nschemes = ["prop"]\n[scenario]\nN1 = 8\nN2 = 8\n'
                                     '[sweep.grid]\nT = [60, 80, 100, 120]\n')
    proc, children = _start_with_children(["verify", "campaign", "t.toml", "-o", "out", "--workers", "2",
                                           "--no-progress"], 3, tmp_path)
    code, err = _stop_and_reap(proc, signal.SIGTERM, children)
    assert code == 143, err
    assert "leaked" not in err and "Traceback" not in err and "Warning" not in err, err
    assert err.strip().splitlines()[-1].startswith("terminated (SIGTERM); finished runs are stored")
    assert [c for c in children if _alive(c)] == []


def test_a_closed_stdout_ends_quietly(tmp_path):
    for argv in (["planner", "scenario"], ["verify", "default-campaign"]):
        proc = subprocess.Popen([PYTHON, "-m", *argv], cwd=tmp_path, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        proc.stdout.close()  # `| head -1` that has already gone
        err = proc.stderr.read()
        assert proc.wait(timeout=30) == 141 and err == "", (argv, err)


def test_numpy_warnings_do_not_reach_the_terminal(tmp_path):
    code = ("import numpy as np; from foundation.cli import run_command; "
            "raise SystemExit(run_command(lambda: int(np.isinf(np.ones(3) * 1e308 * 10).all() - 1)))")
    proc = subprocess.run([PYTHON, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    loud = subprocess.run([PYTHON, "-c", "import numpy as np; np.ones(3) * 1e308 * 10"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert "RuntimeWarning" in loud.stderr  # the negative control: numpy does warn


def test_a_bound_udp_port_is_refused_to_a_second_autopilot(tmp_path):
    from linksim.mock_autopilot.launch import launch_autopilot

    with launch_autopilot(["udpin:127.0.0.1:0"]) as first:
        port = first.ports[0]
        second = _run("linksim", "autopilot", "--url", f"udpin:127.0.0.1:{port}", cwd=tmp_path, timeout=30)
        assert first.poll() is None
    assert second.returncode == 2, second.stderr
    assert second.stderr.strip().splitlines() == [
        f"autopilot: connection string 'udpin:127.0.0.1:{port}': UDP port {port} is already in use (another "
        f"autopilot or program is bound to it); choose another port"]


def test_the_mock_forgets_silent_udp_peers():
    from pymavlink import mavutil

    from linksim.mock_autopilot.autopilot import MockAutopilot
    from linksim.mock_autopilot.settings import AutopilotSettings

    with MockAutopilot(AutopilotSettings(urls=("udpin:127.0.0.1:0",), peer_timeout=0.5)) as ap:
        client = mavutil.mavlink_connection(ap.links[0].client_url(), source_system=255, source_component=190)
        try:
            client.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            assert client.recv_match(type="HEARTBEAT", blocking=True, timeout=10) is not None  # it was a peer
            deadline = time.monotonic() + 10
            while ap.open_links[0].conn.clients and time.monotonic() < deadline:
                time.sleep(0.1)
            assert not ap.open_links[0].conn.clients  # silent for 0.5 s: forgotten, no more telemetry to it
            while client.recv_msg() is not None:  # drain what was sent before
                pass
            time.sleep(1.5)
            assert client.recv_match(blocking=False) is None
        finally:
            client.close()


def test_fly_notices_a_lost_heartbeat_at_once(inputs, tmp_path):
    from linksim.flight.geodesy import DEFAULT_ORIGIN, PlanFrame
    from linksim.mock_autopilot.launch import launch_autopilot

    lat, lon, _ = PlanFrame(DEFAULT_ORIGIN).to_geodetic(json.loads((inputs / "plan.json").read_text())
                                                        ["scenario"]["q_I"], 0.0)
    events = tmp_path / "events.jsonl"
    with launch_autopilot(["udpin:127.0.0.1:0"], extra_args=["--origin", f"{float(lat):.9f},{float(lon):.9f},488",
                                                             "--events", str(events)]) as mock:
        fly = subprocess.Popen([PYTHON, "-m", "linksim", "fly", str(inputs / "plan.json"), "--autopilot",
                                mock.client_url(0), "--link-timeout", "2", "--tlog", "f.tlog", "-o", "f.json"],
                               cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            deadline = time.monotonic() + 60
            while '"armed"' not in (events.read_text() if events.exists() else "") and time.monotonic() < deadline:
                time.sleep(0.1)
            assert fly.poll() is None, fly.stderr.read()
            os.kill(mock.pid, signal.SIGKILL)  # the vehicle dies mid-flight
            killed = time.monotonic()
            _, err = fly.communicate(timeout=30)
        finally:
            if fly.poll() is None:
                fly.kill()
                fly.wait(timeout=10)
    assert time.monotonic() - killed < 2 + 5  # the link's timeout, plus a loaded machine's slack
    assert fly.returncode == 3, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "lost the autopilot's HEARTBEAT" in lines[0] and "link timeout 2 s" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["events.jsonl"]  # no partial .tlog, no document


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


def _spawned(pid: int) -> list[int]:
    """The children of ``pid`` started by multiprocessing's spawn (pool or Dask workers)."""
    out = []
    for child in _children(pid):
        try:
            if b"spawn_main" in Path(f"/proc/{child}/cmdline").read_bytes():
                out.append(child)
        except OSError:
            pass
    return out


def _runs_in_flight(out: Path) -> bool:
    import sqlite3

    try:
        with sqlite3.connect(f"file:{out / 'campaign.sqlite'}?mode=ro", uri=True, timeout=1) as conn:
            return conn.execute("SELECT COUNT(*) FROM runs WHERE status = 'running'").fetchone()[0] > 0
    except sqlite3.Error:
        return False


def _ignores_sigint(pid: int) -> bool:
    status = Path(f"/proc/{pid}/status").read_text()
    mask = int(next(line.split()[1] for line in status.splitlines() if line.startswith("SigIgn:")), 16)
    return bool(mask & (1 << (signal.SIGINT - 1)))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_dask_workers_follow_the_pool_policy(tmp_path):
    (tmp_path / "t.toml").write_text('name = "t"\nschemes = ["prop"]\n[scenario]\nN1 = 8\nN2 = 8\n'
                                     '[sweep.grid]\nT = [60, 80, 100, 120]\n')
    proc = subprocess.Popen([PYTHON, "-m", "verify", "campaign", "t.toml", "-o", "out", "--workers", "2",
                             "--executor", "dask", "--no-progress"], cwd=tmp_path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None and not _runs_in_flight(tmp_path / "out"):
        time.sleep(0.5)  # runs are submitted once the cluster's workers have started
    workers = _spawned(proc.pid)
    if proc.poll() is not None or len(workers) < 2:
        proc.kill()
        pytest.fail(f"no Dask workers: {workers} {proc.communicate(timeout=20)[1]}")
    assert all(_ignores_sigint(w) for w in workers)  # the parent owns Ctrl-C, as for a pool worker
    _stop_and_reap(proc, signal.SIGKILL, workers)
    assert [w for w in workers if _alive(w)] == []  # no worker computing for no one


def test_key_files_and_log_streams_are_written_as_outputs(tmp_path):
    from foundation.io import open_stream
    from foundation.keys import MAVLINK_SIGNING, read_key_file, write_key

    os.mkfifo(tmp_path / "fifo")
    with pytest.raises(FileError, match="is a named pipe"):  # it once blocked, waiting for a reader
        write_key(tmp_path / "fifo", b"k" * 32)
    with pytest.raises(FileError, match="is a named pipe"):
        open_stream(tmp_path / "fifo", "mock autopilot log")
    with pytest.raises(FileError, match="is a directory"):
        open_stream(tmp_path, "mock autopilot log")
    key = write_key(tmp_path / "k.hex", b"k" * 32)
    assert read_key_file(key, MAVLINK_SIGNING) == b"k" * 32 and key.stat().st_mode & 0o777 == 0o600
    with open_stream(tmp_path / "log", "mock autopilot log") as log, open_stream(tmp_path / "log", append=True) as more:
        log.write(b"first\n")
        log.flush()
        more.write(b"second\n")
    assert (tmp_path / "log").read_text() == "first\nsecond\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo", "k.hex", "log"]  # no temporary left
