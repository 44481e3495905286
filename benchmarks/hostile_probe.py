"""Hostile-input probe of every command line: each case runs as a user would run it (a
subprocess) and is judged clean or not.

    python -m benchmarks.hostile_probe                 # all cases -> benchmarks/results/hostile_probe.{json,md}
    python -m benchmarks.hostile_probe --only fly      # the cases whose name contains 'fly' (no results written)

The commands and their options are enumerated from the ``--help`` of ``python -m planner``,
``python -m linksim`` and ``python -m verify``; every option that takes a value is given hostile
values (non-numbers, NaN/inf, 5000-digit and huge numbers, negative, zero, out of range, unknown
choices), every input file hostile files (missing, directory, FIFO, /dev/zero, empty, truncated,
binary, over the size cap, duplicate JSON keys, NaN, 5000-digit integers, a wrong type in each
field, deep nesting), every output hostile paths (/dev/null, a node of /dev/full, FIFO,
directory, trailing slash, symbolic link, a path equal to an input, a parent that is a file,
an over-long name, /proc), and running commands are sent SIGTERM, SIGINT and SIGKILL, have
their stdout closed, and the mock autopilot is given a UDP port already in use.

A case is **clean** when it behaves as README.md's "Bad input, files and exit codes" promises:

- *the documented exit code*: 2 for a refused input (exactly 2 where the case must be refused:
  a non-number, NaN, a missing file, ...), else one of the command's documented codes
  (0, 1 FAIL, 3 inconclusive or an incomplete flight); 143 after SIGTERM, 130 after SIGINT,
  0 or 141 with a closed stdout;
- *one stderr line naming the culprit* whenever the command does not succeed (the option, key,
  file or URL, or the value given when it is not a plain number: :func:`names_culprit`), and no
  traceback and no Python warning in any case;
- *nothing replaced*: every file the case prepared (a FIFO, a device node, a symbolic link, an
  input) is of the same kind, size and modification time afterwards, except an output the
  command wrote on success (a link's target, a device written into);
- *nothing left behind*: no temporary file (``.*.tmp``) and, when the command fails, no new
  file at all;
- after SIGKILL, which no program can handle, only the exit, no orphan and no temporary file
  are judged;
- *no orphan*: no process the command started (found via /proc while it ran) is alive 3 s
  after it ended;
- *no hang*: it ends within its bound (10 s for a case that must fail fast; a few tens of
  seconds for a legitimate run at a tiny size), else it is killed and counted unclean. As in
  the test suite, a bound is wall time on an idle machine: it is scaled by how starved this one
  is when the case starts (the 1-minute load average per usable core, 1 to 8 times).

Cases run in their own directory under a temporary directory, at most two at a time.
``--rerun`` runs again only the cases the last results list as unclean (after a fix) and
updates those results.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import socket
import stat
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

from benchmarks.common import json_with_token
from foundation.io import write_json_atomic, write_text_atomic

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
PYTHON = sys.executable

COMMANDS = {"planner": ("solve", "check", "scenario"),
            "linksim": ("check", "autopilot", "fly", "export-qgc", "export-waypoints", "import-qgc"),
            "verify": ("campaign", "report", "paper", "certainty", "flight-price", "default-campaign")}
#: A cheap valid command line of each command, {in} the inputs directory; a hostile option is
#: added to it. Sweeps (paper, certainty, flight-price) take minutes even at N = 8: only values
#: that must be refused are given to them.
BASE = {
    "planner solve": "--set N1=4 --set N2=4 --scheme ben2 -o out.json",
    "planner check": "{in}/plan.json",
    "planner scenario": "",
    "linksim check": "{in}/plan.json --trials 2000 -q -o out.json",
    "linksim autopilot": "--url udpin:127.0.0.1:0",
    "linksim fly": "{in}/plan.json -o out.json",
    "linksim export-qgc": "{in}/plan.json -o out.plan",
    "linksim export-waypoints": "{in}/plan.json -o out.waypoints",
    "linksim import-qgc": "{in}/good.plan -o out.json",
    "verify campaign": "{in}/one.toml -o out --no-progress",
    "verify report": "store",
    "verify paper": "-o out --no-progress --set N1=4 --set N2=4",
    "verify certainty": "-o out --no-progress --set N1=4 --set N2=4",
    "verify flight-price": "-o out --no-progress --set N1=4 --set N2=4",
    "verify default-campaign": "",
}
#: Commands whose accepted run takes more than a few seconds: their bound when a case may succeed.
SLOW = {"linksim fly": 90.0, "verify campaign": 60.0}
SWEEPS = ("verify paper", "verify certainty", "verify flight-price")
#: Options naming an output (everything else with a file-like metavar is an input).
OUTPUT_OPTIONS = {"-o", "--output", "--tlog", "--rrd", "--fence-output", "--events"}
FILE_METAVARS = re.compile(r"(FILE|DIR|\.json|\.toml|\.plan|\.waypoints)$")
DOCUMENTED_CODES = {0, 1, 2, 3}
LONG_NAME = "x" * 300

#: Hostile values of a numeric option: (value, must be refused).
NUMBERS = [("nan", True), ("abc", True), ("inf", True), ("9" * 5000, True), ("-1", False), ("0", False),
           ("1e308", False)]
#: Hostile values of a comma-list option (N,E; LAT,LON[,ALT]; H[,V]).
LISTS = [("nan,0", True), ("abc", True), ("0,inf", True), ("1,2,3,4,5", True), ("9" * 5000 + ",0", True),
         ("1e308,1e308", False), ("-1,-1", False)]
URLS = [("notaurl", True), ("udpin:127.0.0.1:99999", True), ("udpin:127.0.0.1:-1", True),
        ("tcp:999.1.1.1:5760", True), ("udpin::", True), ("tcp://127.0.0.1:9", True), ("", True)]
SCHEDULERS = [("notaurl", True), ("tcp://127.0.0.1:99999", True), ("tcp://127.0.0.1:9", True), ("", True)]


@dataclass(frozen=True)
class Case:
    """One probe case: ``argv`` after ``python -m`` ({in}: the inputs directory)."""

    name: str
    family: str
    argv: tuple[str, ...]
    refuse: bool = True              # must end with exit 2 and one line naming a culprit
    culprits: tuple[str, ...] = ()   # any of these (normalized) in the stderr line
    bound: float = 10.0
    prepare: tuple[tuple[str, str], ...] = ()  # (name in the case directory, what to make there)
    outputs: tuple[str, ...] = ()    # names the command may write on success
    signal_after: tuple[int, int] | None = None  # (signal, child processes to await first)
    close_stdout: bool = False
    ready_then_term: bool = False    # a server: SIGTERM once it printed its 'ready' line
    codes: frozenset = frozenset(DOCUMENTED_CODES)


@dataclass
class Outcome:
    name: str
    family: str
    command: str
    exit_code: int | None
    stderr_lines: int
    first_line: str
    traceback: bool
    changed: list[str]
    left_behind: list[str]
    orphans: list[int]
    wall_s: float
    bound_s: float
    timed_out: bool
    clean: bool = False
    why: list[str] = field(default_factory=list)


# ------------------------------------------------------------------ enumeration of options
def command_options(package: str, command: str) -> list[tuple[str, str]]:
    """(option, metavar) of every option of a command that takes a value, from its ``--help``."""
    text = subprocess.run([PYTHON, "-m", package, command, "--help"], capture_output=True, text=True,
                          cwd=ROOT, timeout=60, env=_env()).stdout
    section = text.split("options:", 1)[-1]
    found = []
    for line in section.splitlines():
        m = re.match(r"  (-\w)?(?:, )?(--[\w-]+)?\s(\S+)", line)
        if not m or line[2:3] != "-" or m.group(3).startswith(("-", "show")):
            continue
        name = m.group(2) or m.group(1)
        metavar = m.group(3).rstrip(",")
        if name in ("--help",) or not metavar or metavar[0].islower() and not metavar.startswith("{"):
            continue
        found.append((name, metavar))
    return found


def rotate(values: list, index: int, count: int) -> list:
    """The first of ``values`` and ``count`` of the others, taken in turn by ``index``: over many
    options or keys every hostile value is given many times, without every pair being tried."""
    rest = values[1:]
    return [values[0]] + [rest[(index * count + k) % len(rest)] for k in range(min(count, len(rest)))]


def _norm(text: str) -> str:
    return re.sub(r"[^a-z0-9]", "", text.lower())


def option_cases(package: str, command: str) -> list[Case]:
    """Hostile values for every option of one command."""
    key = f"{package} {command}"
    base = tuple(BASE[key].split())
    cases = []
    for index, (option, metavar) in enumerate(command_options(package, command)):
        if option == "--set" or option == "--tolerance":
            continue  # KEY=VALUE: see key_cases
        if FILE_METAVARS.search(metavar) or metavar in ("FILE",):
            continue  # files: see input_cases and output_cases
        if metavar.startswith("{"):
            values = [("bogus", True), ("", True)]
        elif metavar.startswith(("URL", "tcp://")):
            values = SCHEDULERS if metavar.startswith("tcp") else URLS
        elif "," in metavar or ";" in metavar:
            values = LISTS
        elif metavar in ("TEXT",):
            values = [("", False), ("two\nlines " + "x" * 5000, False)]
        else:
            values = NUMBERS
        for value, refuse in rotate(values, index, 1):
            if key in SWEEPS and not refuse:
                continue
            argv = (package, command, *base, f"{option}={value}")
            cases.append(_case(f"{key} {option}={value[:24]}", "option value", argv, key, refuse,
                               (option, f"{option}={value}")))
    return cases


def _case(name, family, argv, key, refuse, culprits, **kw) -> Case:
    ready = key == "linksim autopilot"
    bound = kw.pop("bound", None) or (10.0 if refuse else SLOW.get(key, 30.0))
    return Case(name, family, tuple(argv), refuse, tuple(culprits), bound=bound,
                outputs=kw.pop("outputs", _base_outputs(key)), ready_then_term=ready and not refuse, **kw)


def _base_outputs(key: str) -> tuple[str, ...]:
    return ("out.json", "out.plan", "out.waypoints", "out", "bench", "store")


#: Scenario keys given hostile values through --set (the values the solver must never see).
SCENARIO_VALUES = [("nan", True), ("abc", True), ("inf", True), ("9" * 5000, True), ("1e308", False),
                   ("-1", False), ("0", False)]


def scenario_keys() -> list[str]:
    out = subprocess.run([PYTHON, "-m", "planner", "scenario"], capture_output=True, text=True, cwd=ROOT,
                         timeout=60, env=_env()).stdout
    return [line.split(" = ")[0] for line in out.splitlines() if " = " in line]


def key_cases() -> list[Case]:
    """--set KEY=VALUE with hostile values for every scenario key (solve), a few on the sweeps,
    and --tolerance NAME=VALUE of fly."""
    cases = []
    for index, key in enumerate(scenario_keys()):
        for value, refuse in [SCENARIO_VALUES[index % len(SCENARIO_VALUES)]]:
            if key in ("N1", "N2") and value in ("-1", "0"):
                refuse = True
            argv = ("planner", "solve", "--set", "N1=4", "--set", "N2=4", "--scheme", "ben2", "-o", "out.json",
                    "--set", f"{key}={value}")
            cases.append(_case(f"planner solve --set {key}={value[:16]}", "scenario value", argv,
                               "planner solve", refuse, (key,)))
    for sweep in SWEEPS[:3]:
        for value in ("nan", "9" * 5000):
            argv = ("verify", sweep.split()[1], *BASE[sweep].split(), "--set", f"eps={value}")
            cases.append(_case(f"{sweep} --set eps={value[:16]}", "scenario value", argv, sweep, True, ("eps",)))
        cases.append(_case(f"{sweep} --set bogus=1", "scenario value",
                           ("verify", sweep.split()[1], *BASE[sweep].split(), "--set", "bogus=1"), sweep, True,
                           ("bogus",)))
    for spec in ("bogus=1", "max_position_error_m=nan", "max_position_error_m=abc", "novalue", "=3"):
        argv = ("linksim", "fly", "{in}/plan.json", "-o", "out.json", "--tolerance", spec)
        cases.append(_case(f"linksim fly --tolerance {spec}", "option value", argv, "linksim fly", True,
                           ("tolerance", spec.split("=")[0] or spec)))
    return cases


# ------------------------------------------------------------------ hostile input files
#: (name, how the file is made from a good one) for every kind of input.
def make_inputs(d: Path) -> None:
    """The inputs directory: good files and every kind of hostile one."""
    from planner.plan import plan_to_dict
    from planner.scenario import build_scenario
    from planner.plan import solve_plan

    d.mkdir(parents=True, exist_ok=True)
    plan = plan_to_dict(solve_plan(build_scenario(overrides=("N1=4", "N2=4")), "ben2"))
    write_json_atomic(plan, d / "plan.json")
    (d / "scenario.toml").write_text("N1 = 4\nN2 = 4\n")
    (d / "one.toml").write_text('name = "one"\nschemes = ["ben2"]\nseeds = [1]\n\n[scenario]\nN1 = 6\nN2 = 6\n')
    (d / "key32").write_bytes(b"k" * 32)
    os.mkfifo(d / "fifo")
    (d / "a_dir").mkdir()
    env = _env()
    subprocess.run([PYTHON, "-m", "linksim", "export-qgc", str(d / "plan.json"), "-o", str(d / "good.plan")],
                   cwd=d, env=env, check=True, capture_output=True, timeout=120)
    subprocess.run([PYTHON, "-m", "verify", "campaign", str(d / "one.toml"), "-o", str(d / "store"),
                    "--no-progress"], cwd=d, env=env, check=True, capture_output=True, timeout=300)
    _variants(d, "plan.json", plan, json_caps=32 << 20)
    _variants(d, "good.plan", json.loads((d / "good.plan").read_text()), json_caps=32 << 20)
    for name, text in (("scenario.toml", (d / "scenario.toml").read_text()), ("one.toml", (d / "one.toml").read_text())):
        _text_variants(d, name, text, cap=1 << 20)
        (d / f"deep.{name}").write_text("x = " + "[" * 100_000 + "]" * 100_000 + "\n")
        (d / f"bigint.{name}").write_text(text + f"xbig = {'9' * 5000}\n")
        (d / f"int65.{name}").write_text(text.replace("N1 = ", "N1 = 99999999999999999999 #", 1))
    _toml_field_types(d)
    _store_variants(d)


def _text_variants(d: Path, name: str, text: str, cap: int) -> None:
    (d / f"empty.{name}").write_text("")
    (d / f"truncated.{name}").write_text(text[: len(text) // 2])
    (d / f"binary.{name}").write_bytes(b"\xff\xfe\x00\x01" + os.urandom(64))
    with open(d / f"huge.{name}", "wb") as fh:  # sparse: over the cap without using the disk
        fh.truncate(cap + 1)


def _first_number(doc, where=()):
    if isinstance(doc, (int, float)) and not isinstance(doc, bool):
        return where
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    for k, v in items:
        found = _first_number(v, (*where, k))
        if found is not None:
            return found
    return None


#: The wrong-typed values a field of a JSON input is given, one in turn.
WRONG_TYPES = {"str": '"x"', "null": "null", "list": "[]", "object": "{}"}


def _variants(d: Path, name: str, doc: dict, json_caps: int) -> None:
    text = json.dumps(doc)
    _text_variants(d, name, text, json_caps)
    first_key = next(iter(doc))
    (d / f"dup.{name}").write_text(text.replace(f'"{first_key}": ', f'"{first_key}": 1, "{first_key}": ', 1))
    (d / f"deep.{name}").write_text("[" * 100_000 + "]" * 100_000)
    where = _first_number(doc)
    (d / f"nan.{name}").write_text(json_with_token(doc, where, "NaN"))
    (d / f"bigint.{name}").write_text(json_with_token(doc, where, "9" * 5000))
    (d / f"list.{name}").write_text("[1, 2, 3]")
    types = list(WRONG_TYPES.items())
    for index, path in enumerate(_field_paths(doc)):
        value = doc
        for key in path:
            value = value[key]
        # a type the field does not have (an object for an object field is no wrong type)
        others = [t for t in types if type(json.loads(t[1])) is not type(value)]
        for tag, token in [others[index % len(others)]]:
            label = "~".join(str(p) for p in path)  # '~': nested (keys hold '_')
            (d / f"type-{label}-{tag}.{name}").write_text(json_with_token(doc, path, token))


def _field_paths(doc: dict) -> list[tuple]:
    """Every top-level field and the fields one level down of the scenario, metrics and mission."""
    paths = []
    for key, value in doc.items():
        paths.append((key,))
        if isinstance(value, dict) and key in ("scenario", "mission"):
            paths.extend((key, k) for k in value)
        elif isinstance(value, list) and value:
            paths.append((key, 0))
    return paths


def _toml_field_types(d: Path) -> None:
    for key in ("N1", "eps", "q_W", "covert_criterion", "T"):
        for tag, value in (("str", '"x"'), ("list", "[1, 2, 3]"), ("bool", "true"), ("table", "{a = 1}")):
            (d / f"type-{key}-{tag}.scenario.toml").write_text(f"N1 = 4\nN2 = 4\n{key} = {value}\n"
                                                               .replace("N1 = 4\n", "", key == "N1"))
    base = (d / "one.toml").read_text()
    for key, value in (("name", "1"), ("schemes", '"ben2"'), ("seeds", '"x"'), ("seeds", "[-1]"),
                       ("scenario", "1"), ("schemes", "[1]"), ("seeds", f"[{'9' * 30}]"), ("name", '""')):
        lines = [line for line in base.splitlines() if not line.startswith(f"{key} =") and
                 not (key == "scenario" and (line.startswith(("[scenario]", "N1", "N2"))))]
        text = f"{key} = {value}\n" + "\n".join(lines) + "\n"
        (d / f"type-{key}-{_norm(value)[:8] or 'empty'}.one.toml").write_text(text)
    (d / "grid.one.toml").write_text(base + "[sweep.grid]\neps = \"x\"\n")
    (d / "mc.one.toml").write_text(base + "[montecarlo]\ntrials = \"x\"\n")
    (d / "mcneg.one.toml").write_text(base + "[montecarlo]\ntrials = -5\n")
    (d / "unknown.one.toml").write_text(base + "bogus = 1\n")


def _store_variants(d: Path) -> None:
    """Copies of the campaign store with one row's JSON valid but its inner fields wrong."""
    import sqlite3

    conn = sqlite3.connect(d / "store" / "campaign.sqlite")
    columns = [r[1] for r in conn.execute("PRAGMA table_info(runs)")]
    row = dict(zip(columns, conn.execute("SELECT * FROM runs LIMIT 1").fetchone()))
    conn.close()
    json_columns = [c for c, v in row.items() if isinstance(v, str) and v[:1] in "{["]
    for column in json_columns:
        for tag, value in (("str", '"x"'), ("dropkey", _drop_first_key(row[column])), ("badjson", "[1, 2")):
            target = d / f"store-{column}-{tag}"
            shutil.copytree(d / "store", target)
            conn = sqlite3.connect(target / "campaign.sqlite")
            conn.execute(f"UPDATE runs SET {column} = ?", (value,))
            conn.commit()
            conn.close()
    for tag, statement in (("norows", "DELETE FROM runs"), ("notable", "DROP TABLE runs")):
        target = d / f"store-{tag}"
        shutil.copytree(d / "store", target)
        conn = sqlite3.connect(target / "campaign.sqlite")
        conn.execute(statement)
        conn.commit()
        conn.close()


def _drop_first_key(text: str) -> str:
    doc = json.loads(text)
    if isinstance(doc, dict) and doc:
        doc.pop(next(iter(doc)))
    return json.dumps(doc)


#: Input arguments: (argv with @ for the input, kind of file); the command is its first two words.
INPUT_SLOTS = [
    ("planner check @", "plan.json"),
    ("planner check --allow-edited @", "plan.json"),
    ("linksim check @ --trials 2000 -q -o out.json", "plan.json"),
    ("linksim check --allow-edited @ --trials 2000 -q -o out.json", "plan.json"),
    ("linksim export-qgc --allow-edited @ -o out.plan", "plan.json"),
    ("linksim export-waypoints @ -o out.waypoints", "plan.json"),
    ("linksim fly @ -o out.json", "plan.json"),
    ("linksim autopilot --url udpin:127.0.0.1:0 --plan @", "plan.json"),
    ("linksim import-qgc @ -o out.json", "good.plan"),
    ("planner scenario @", "scenario.toml"),
    ("planner solve @ --scheme ben2 -o out.json", "scenario.toml"),
    ("linksim autopilot --url udpin:127.0.0.1:0 --scenario @", "scenario.toml"),
    ("verify campaign @ -o out --no-progress", "one.toml"),
    ("planner check {in}/plan.json --sign-key @", "key"),
    ("linksim check {in}/plan.json --trials 2000 -q --sign-key @", "key"),
    ("linksim fly {in}/plan.json -o out.json --signing-key @", "key"),
    ("linksim autopilot --url udpin:127.0.0.1:0 --signing-key @", "key"),
    ("verify campaign {in}/one.toml -o out --no-progress --sign-key @", "key"),
    ("verify report @", "store"),
]
GENERIC = ("missing", "a_dir", "fifo", "/dev/zero", "empty", "truncated", "binary", "huge")


def _command(template: str) -> str:
    """The command of an argv template: ``planner check``, ``linksim fly``, ..."""
    return " ".join(template.split()[:2])


def input_cases(d: Path) -> list[Case]:
    """Every hostile file for every input argument."""
    cases = []
    for template, kind in INPUT_SLOTS:
        key = _command(template)
        for path in _hostile_files(d, kind, template):
            name = Path(path).name
            prepare = ()
            if kind == "store" and name.startswith("store"):  # the report is written into it: a copy
                prepare, path = ((name, f"copy:{name}"),), name
            argv = [path if a == "@" else a for a in template.split()]
            culprits = (name, "plan.json") if "{in}/plan.json" in template else (name,)
            cases.append(_case(f"{template.split(' @')[0][:40]} <- {name[:40]}", "input file", argv, key,
                               not may_be_accepted(name, template), culprits, prepare=prepare,
                               outputs=(name, *_base_outputs(key))))
    return cases


def may_be_accepted(name: str, template: str) -> bool:
    """Whether a command may accept this hostile file (and must then succeed cleanly): an empty
    or half scenario file is the defaults with fewer keys set; a QGroundControl plan's fields
    are read only where the schedule needs them (QGroundControl ignores the others too); a
    ``--sign-key`` file is any 16 bytes or more (an HMAC key); a report reads only some fields
    of a stored run, and a store of no runs is a campaign not yet run."""
    if "--sign-key @" in template and name.startswith("binary."):
        return True
    if name.startswith("store-"):
        return name == "store-norows" or (name.endswith("-dropkey") and name != "store-metrics-dropkey")
    return name in ("empty.scenario.toml", "truncated.scenario.toml") or (
        name.startswith("type-") and name.endswith(".good.plan"))


def _hostile_files(d: Path, kind: str, template: str) -> list[str]:
    generic = ["{in}/missing", "{in}/a_dir", "{in}/fifo", "/dev/zero"]
    if template.startswith(("planner solve", "linksim export-waypoints", "linksim fly @")):
        return generic + [f"{{in}}/{t}.{kind}" for t in ("empty", "binary", "huge")]  # the same reader
    if kind == "key":
        return generic + ["{in}/empty.scenario.toml", "{in}/binary.scenario.toml", "{in}/huge.scenario.toml"]
    if kind == "dir":
        return ["{in}/missing", "{in}/fifo", "{in}/plan.json", "/dev/zero"]
    if kind == "store":
        return generic + sorted("{in}/" + p.name for p in d.iterdir() if p.name.startswith("store-"))
    names = [f"{{in}}/{t}.{kind}" for t in ("empty", "truncated", "binary", "huge", "deep", "bigint")]
    if "autopilot" in template:  # reads them as the other commands do: the common cases only
        return generic + names[:4]
    if kind.endswith(".toml"):
        names += [f"{{in}}/int65.{kind}"] + sorted("{in}/" + p.name for p in d.iterdir()
                                                    if p.name.endswith(kind) and p.name.startswith(
                                                        ("type-", "grid", "mc", "unknown")))
        return generic + names
    names += [f"{{in}}/{t}.{kind}" for t in ("dup", "nan", "list")]
    if "--allow-edited" in template or kind == "good.plan":  # field types matter past the hash
        nested = template.startswith("planner check") or kind == "good.plan"  # one level down too
        names += sorted("{in}/" + p.name for p in d.iterdir() if p.name.startswith("type-") and
                        p.name.endswith("." + kind) and (nested or "~" not in p.name))
    return generic + names


# ------------------------------------------------------------------ hostile output paths
#: Output arguments: (argv with @ for the output, input the output must not equal); the command is
#: its first two words.
OUTPUT_SLOTS = [
    ("planner solve in.toml --scheme ben2 -o @", "in.toml"),
    ("linksim check in.json --trials 2000 -q -o @", "in.json"),
    ("linksim export-qgc in.json -o @", "in.json"),
    ("linksim export-waypoints in.json -o @", "in.json"),
    ("linksim export-waypoints in.json -o w.waypoints --fence-output @", "in.json"),
    ("linksim import-qgc in.plan -o @", "in.plan"),
    ("linksim fly in.json -o @", "in.json"),
    ("linksim fly in.json -o f.json --tlog @", "in.json"),
    ("linksim fly in.json -o f.json --rrd @", "in.json"),
    ("linksim autopilot --url udpin:127.0.0.1:0 --plan in.json --events @", "in.json"),
    ("verify campaign in.toml --no-progress -o @", "in.toml"),
    ("verify paper --no-progress --set N1=4 --set N2=4 -o @", None),
    ("verify certainty --no-progress --set N1=4 --set N2=4 -o @", None),
    ("verify flight-price --no-progress --set N1=4 --set N2=4 -o @", None),
]
#: (output argument, what the case directory holds first, may the command succeed)
OUTPUTS = [
    ("fifo", ("fifo", "fifo"), False), ("a_dir", ("a_dir", "dir"), False), ("new_dir/", (), False),
    ("regfile/x.out", ("regfile", "file"), False), (LONG_NAME, (), False), ("/proc/x.out", (), False),
    ("full", ("full", "devfull"), False), ("null", ("null", "devnull"), True),
    ("link.out", ("link.out", "symlink"), True), ("", (), False),
]


def output_cases(d: Path) -> list[Case]:
    cases = []
    for template, source in OUTPUT_SLOTS:
        key = _command(template)
        is_dir = key.startswith("verify")
        prepare = _inputs_for(template)
        for value, made, may_succeed in OUTPUTS:
            may_succeed = may_succeed or (is_dir and value in ("a_dir", "new_dir/"))  # an empty or new directory
            if (is_dir and value in ("null", "full", "link.out")) or (key in SWEEPS and may_succeed):
                continue
            argv = [value if a == "@" else a for a in template.split()]
            culprit = value.rstrip("/").split("/")[0] if value.startswith(("regfile",)) else value[:60]
            cases.append(_case(f"{template.split(' @')[0][:44]} -> {value[:20] or '(empty)'}", "output path",
                               argv, key, not may_succeed, (culprit or "empty", "path"), prepare=prepare + ((made,) if made else ()),
                               outputs=("f.json", "w.waypoints", value),
                               # a full device refuses only what is written: after the run, at its end
                               bound=SLOW.get(key) if made and made[1] == "devfull" else None))
        if source is not None:
            argv = [source if a == "@" else a for a in template.split()]
            cases.append(_case(f"{template.split(' @')[0][:44]} -> its input", "output path", argv, key, True,
                               (source,), prepare=prepare))
    return cases


def _inputs_for(template: str) -> tuple:
    made = []
    for name, source in (("in.json", "plan.json"), ("in.toml", "one.toml"), ("in.plan", "good.plan")):
        if f" {name}" in template:
            made.append((name, f"copy:{source}"))
    if "verify campaign in.toml" not in template and ("in.toml", "copy:one.toml") in made:
        made = [m for m in made if m[0] != "in.toml"] + [("in.toml", "copy:scenario.toml")]
    return tuple(made)


# ------------------------------------------------------------------ signals, pipes, ports
def process_cases() -> list[Case]:
    running = {
        "planner solve": (("planner", "solve", "--workers", "2", "-o", "p.json"), 2),
        "linksim check": (("linksim", "check", "{in}/plan.json", "--workers", "2", "--trials", "50000000", "-q",
                           "-o", "c.json"), 2),
        "verify campaign": (("verify", "campaign", "c.toml", "-o", "out", "--workers", "2", "--no-progress"), 3),
        "linksim fly": (("linksim", "fly", "{in}/plan.json", "-o", "f.json", "--tlog", "f.tlog"), 1),
    }
    campaign = ('name = "t"\nschemes = ["prop"]\n[scenario]\nN1 = 8\nN2 = 8\n'
                '[sweep.grid]\nT = [60, 80, 100, 120]\n')
    cases = []
    for key, (argv, children) in running.items():
        prepare = (("c.toml", "text:" + campaign),) if key == "verify campaign" else ()
        for sig, code in ((signal.SIGTERM, 143), (signal.SIGINT, 130), (signal.SIGKILL, -9)):
            outputs = ("out",) if key == "verify campaign" else ()  # finished runs are kept
            cases.append(Case(f"{key} <- {signal.Signals(sig).name}", "signal", argv, refuse=False,
                              culprits=("terminated", "interrupted"), bound=60.0, prepare=prepare,
                              outputs=outputs, signal_after=(sig, children), codes=frozenset({code})))
    for argv in (("planner", "scenario"), ("verify", "default-campaign"), ("planner", "check", "{in}/plan.json"),
                 ("linksim", "import-qgc", "{in}/good.plan"), ("planner", "solve", "--set", "N1=4", "--set",
                                                               "N2=4", "--scheme", "ben2", "-o", "p.json"),
                 ("linksim", "check", "{in}/plan.json", "--trials", "2000", "-o", "c.json")):
        cases.append(Case(f"{' '.join(argv[:2])} | head -c1", "closed stdout", argv, refuse=False, bound=30.0,
                          outputs=("p.json", "c.json"), close_stdout=True, codes=frozenset({0, 3, 141})))
    return cases


def port_in_use_case(port: int) -> Case:
    return Case("linksim autopilot on a UDP port in use", "mock autopilot",
                ("linksim", "autopilot", "--url", f"udpin:127.0.0.1:{port}"), culprits=(str(port),))


def all_cases(d: Path, port: int) -> list[Case]:
    cases = []
    for package, commands in COMMANDS.items():
        for command in commands:
            cases += option_cases(package, command)
    return cases + key_cases() + input_cases(d) + output_cases(d) + process_cases() + [port_in_use_case(port)]


# ------------------------------------------------------------------ running one case
def _env() -> dict:
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONWARNINGS")}


def _prepare(where: Path, inputs: Path, prepare) -> None:
    for name, what in prepare:
        path = where / name
        if what == "fifo":
            os.mkfifo(path)
        elif what == "dir":
            path.mkdir()
        elif what == "file":
            path.write_text("a regular file\n")
        elif what == "symlink":
            (where / "link_target").write_text("the link's target\n")
            path.symlink_to("link_target")
        elif what in ("devnull", "devfull"):
            try:
                os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3 if what == "devnull" else 7))
            except OSError:  # not root: the device itself
                path.symlink_to("/dev/null" if what == "devnull" else "/dev/full")
        elif what.startswith("copy:"):
            source = inputs / what[5:]
            shutil.copytree(source, path) if source.is_dir() else shutil.copy2(source, path)
        elif what.startswith("text:"):
            path.write_text(what[5:])


def _snapshot(directory: Path) -> dict:
    out = {}
    for p in directory.rglob("*"):
        try:
            info = p.lstat()
        except OSError:
            continue
        out[str(p.relative_to(directory))] = (stat.S_IFMT(info.st_mode),) if stat.S_ISDIR(info.st_mode) else \
            (stat.S_IFMT(info.st_mode), info.st_size, info.st_mtime_ns)
    return out


def _proc_table() -> dict[int, tuple[int, str]]:
    """pid -> (parent pid, start time) of every process."""
    table = {}
    for entry in os.scandir("/proc"):
        if entry.name.isdigit():
            try:
                with open(f"/proc/{entry.name}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            table[int(entry.name)] = (int(fields[1]), fields[19])
    return table


def _descendants(root: int, known: dict[int, str]) -> None:
    table = _proc_table()
    changed = True
    while changed:
        changed = False
        for pid, (ppid, start) in table.items():
            if pid not in known and (ppid == root or ppid in known):
                known[pid] = start
                changed = True


def _alive(pid: int, start: str) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
    except OSError:
        return False
    return fields[0] != "Z" and fields[19] == start


def load_factor(limit: float = 8.0) -> float:
    """How starved this machine is now: the 1-minute load average per usable core (1 to ``limit``)."""
    return min(limit, max(1.0, os.getloadavg()[0] / len(os.sched_getaffinity(0))))


def run_case(case: Case, inputs: Path, scratch: Path, index: int) -> Outcome:
    case = Case(**{**asdict(case), "bound": round(case.bound * load_factor(), 1)})
    where = scratch / f"case{index:04d}"
    where.mkdir()
    _prepare(where, inputs, case.prepare)
    argv = [a.replace("{in}", str(inputs)) for a in case.argv]
    before, inputs_before = _snapshot(where), _snapshot(inputs)
    err_path, out_path = scratch / f"case{index:04d}.err", scratch / f"case{index:04d}.out"
    start = time.monotonic()
    with open(err_path, "wb") as err, open(out_path, "wb") as out:
        proc = subprocess.Popen([PYTHON, "-m", *argv], cwd=where, env=_env(), stdin=subprocess.DEVNULL,
                                stdout=subprocess.PIPE if case.close_stdout else out, stderr=err)
        if case.close_stdout:
            proc.stdout.read(1)
            proc.stdout.close()
        known: dict[int, str] = {}
        timed_out, signalled = False, False
        while proc.poll() is None:
            _descendants(proc.pid, known)
            elapsed = time.monotonic() - start
            if elapsed > case.bound:
                timed_out = True
                break
            if case.signal_after and not signalled and len(known) >= case.signal_after[1]:
                time.sleep(1.0)  # let the workers start computing
                proc.send_signal(case.signal_after[0])
                signalled = True
            if case.ready_then_term and not signalled and b'"ready"' in out_path.read_bytes():
                proc.send_signal(signal.SIGTERM)
                signalled = True
            time.sleep(0.1)
        if timed_out:
            proc.kill()
        code = proc.wait()
        wall = time.monotonic() - start
    deadline = time.monotonic() + 3.0
    while any(_alive(p, s) for p, s in known.items()) and time.monotonic() < deadline:
        time.sleep(0.1)
    orphans = [p for p, s in known.items() if _alive(p, s)]
    for p in orphans + ([p for p, s in known.items() if _alive(p, s)] if timed_out else []):
        try:
            os.kill(p, signal.SIGKILL)
        except OSError:
            pass
    stderr = err_path.read_text(errors="replace")
    return judge(case, argv, where, before, inputs_before, inputs, code, stderr, orphans, wall, timed_out,
                 signalled)


def judge(case, argv, where, before, inputs_before, inputs, code, stderr, orphans, wall, timed_out,
          signalled) -> Outcome:
    lines = [line for line in stderr.strip().splitlines() if line.strip()]
    after = _snapshot(where)
    succeeded = code in (0, 1, 3) or (case.ready_then_term and signalled and code in (0, 143))
    allowed = {o.rstrip("/").split("/")[0] for o in case.outputs if o}
    if succeeded:  # a written output, a link's target, files below a written directory
        allowed |= {"link_target"}
    changed = sorted(k for k, v in before.items() if after.get(k) != v and not
                     (succeeded and k.split("/")[0] in allowed and v[0] != stat.S_IFCHR and v[0] != stat.S_IFLNK
                      and v[0] != stat.S_IFIFO))
    changed += sorted(f"inputs/{k}" for k, v in inputs_before.items() if _snapshot_entry(inputs, k) != v)
    new = sorted(k for k in after if k not in before)
    left = [k for k in new if Path(k).name.startswith(".") and Path(k).name.endswith(".tmp")]
    if not succeeded:  # outputs a signal or a closed stdout ended after they were written may stay
        left += [k for k in new if k not in left and not ((case.signal_after or case.close_stdout)
                                                           and k.split("/")[0] in allowed)]
    tb = "Traceback" in stderr
    outcome = Outcome(case.name, case.family, " ".join(["python -m", *argv]), None if timed_out else code,
                      len(lines), lines[0][:300] if lines else "", tb, changed, sorted(set(left)), orphans,
                      round(wall, 2), case.bound, timed_out)
    why = outcome.why
    if timed_out:
        why.append(f"no end within {case.bound:.0f} s (killed)")
    elif case.refuse and code != 2:
        why.append(f"exit code {code}, not 2 (the input must be refused)")
    elif not case.refuse and code not in case.codes and not (code == 2 and not case.signal_after and not
                                                             case.close_stdout):
        if not (case.ready_then_term and code in (0, 143)):
            why.append(f"exit code {code}, not one of {sorted(case.codes)}")
    if tb:
        why.append("a traceback")
    if re.search(r"\w+Warning\b|leaked", stderr) and code != -9:  # SIGKILL: nothing can be promised
        why.append("a Python warning on stderr")
    failing = code not in (0, 1, 3) and not (case.ready_then_term and code in (0, 143))
    if case.signal_after:  # the command's own progress lines may come first: its last line says why
        lines = lines[-1:]
    if failing and not timed_out and code not in (-9,) and not case.close_stdout:
        if len(lines) != 1:
            why.append(f"{len(lines)} stderr lines, not one")
        elif case.culprits and not names_culprit(lines[0], case.culprits):
            why.append("the stderr line names none of " + ", ".join(repr(c[:40]) for c in case.culprits))
    if case.close_stdout and lines:
        why.append("stderr not empty with a closed stdout")
    if changed:
        why.append("changed: " + ", ".join(changed[:5]))
    if outcome.left_behind:
        why.append("left behind: " + ", ".join(outcome.left_behind[:5]))
    if orphans:
        why.append(f"orphan processes: {orphans}")
    outcome.clean = not why
    return outcome


def names_culprit(line: str, culprits: tuple[str, ...]) -> bool:
    """Whether ``line`` names one of ``culprits``: the text itself (letters and digits compared,
    case ignored), every word of an option (``--mission-timeout``: 'mission' and 'timeout'), or
    for an option given a value that is not a plain number, that value (``'notaurl'``)."""
    text = _norm(line)
    for culprit in culprits:
        if _norm(culprit) and _norm(culprit) in text:
            return True
        name, _, value = culprit.partition("=")
        words = [w for w in re.split(r"[-_]+", name.lstrip("-").lower()) if w]
        if name.startswith("--") and words and all(w in line.lower() for w in words):
            return True
        if len(value) >= 3 and not re.fullmatch(r"[-+0-9.e]+", value) and value[:60].lower() in line.lower():
            return True
    return False


def _snapshot_entry(directory: Path, key: str):
    p = directory / key
    try:
        info = p.lstat()
    except OSError:
        return None
    return (stat.S_IFMT(info.st_mode),) if stat.S_ISDIR(info.st_mode) else \
        (stat.S_IFMT(info.st_mode), info.st_size, info.st_mtime_ns)


# ------------------------------------------------------------------ the whole probe
def summary_markdown(outcomes: list[Outcome], wall_s: float, reruns: int = 0) -> str:
    clean = sum(o.clean for o in outcomes)
    families: dict[str, list[int]] = {}
    for o in outcomes:
        families.setdefault(o.family, [0, 0])
        families[o.family][0] += 1
        families[o.family][1] += o.clean
    lines = ["# Hostile-input probe", "",
             f"{clean} of {len(outcomes)} cases clean ({100 * clean / max(1, len(outcomes)):.1f} %), "
             f"{wall_s / 60:.1f} min wall; `python -m benchmarks.hostile_probe` (definition of clean: the "
             f"module's docstring; bounds scaled by the machine's load)."
             + (f" {reruns} case runs were made again with `--rerun` after fixes (and after corrections of "
                f"what a case expects); the outcomes are the latest." if reruns else ""), "", "| family | cases | clean |", "|---|---:|---:|"]
    lines += [f"| {f} | {n} | {c} |" for f, (n, c) in families.items()]
    lines += ["", "## Unclean cases", ""]
    unclean = [o for o in outcomes if not o.clean]
    lines += [f"- `{o.command}`: {'; '.join(o.why)} (exit {o.exit_code}; stderr: {o.first_line[:160]!r})"
              for o in unclean] or ["(none)"]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", help="run only the cases whose name contains this text (no results written)")
    parser.add_argument("--list", action="store_true", help="list the cases, run none")
    parser.add_argument("--rerun", action="store_true", help="run again only the cases the last results "
                        "list as unclean, and update those results")
    parser.add_argument("--jobs", type=int, default=2, choices=(1, 2), help="cases at a time (default 2)")
    args = parser.parse_args(argv)
    # a process started in the background may ignore SIGINT, and its children would inherit that:
    # handled here, SIGINT is the default again in every command the probe starts
    signal.signal(signal.SIGINT, signal.default_int_handler)
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="hostile-probe-") as tmp, socket.socket(socket.AF_INET,
                                                                                   socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        inputs, scratch = Path(tmp) / "inputs", Path(tmp) / "cases"
        scratch.mkdir()
        make_inputs(inputs)
        cases = all_cases(inputs, busy.getsockname()[1])
        if args.only:
            cases = [c for c in cases if args.only in c.name]
        previous = json.loads((RESULTS / "hostile_probe.json").read_text()) if args.rerun else None
        current = {(c.family, c.name) for c in cases}
        if previous:  # the unclean cases, and cases new since (a case no longer made is dropped)
            known = {(o["family"], o["name"]) for o in previous["outcomes"]}
            unclean = {(o["family"], o["name"]) for o in previous["outcomes"] if not o["clean"]}
            cases = [c for c in cases if (c.family, c.name) in unclean or (c.family, c.name) not in known]
        print(f"{len(cases)} cases", file=sys.stderr)
        if args.list:
            for c in cases:
                print(f"{c.family:15} {c.name}")
            return 0
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            futures = [pool.submit(run_case, c, inputs, scratch, i) for i, c in enumerate(cases)]
            outcomes = []
            for i, fut in enumerate(futures):
                outcomes.append(fut.result())
                if (i + 1) % 50 == 0:
                    print(f"[{i + 1}/{len(cases)}] {sum(o.clean for o in outcomes)} clean", file=sys.stderr)
                if not outcomes[-1].clean:
                    print(f"[{i + 1}/{len(cases)}] UNCLEAN {outcomes[-1].command}: {'; '.join(outcomes[-1].why)}",
                          file=sys.stderr)
    wall = time.monotonic() - started
    if previous:  # the updated cases replace their earlier outcomes
        fresh = {(o.family, o.name): o for o in outcomes}
        kept = [fresh.pop((o["family"], o["name"]), None) or Outcome(**o) for o in previous["outcomes"]
                if (o["family"], o["name"]) in current]
        outcomes = kept + list(fresh.values())
        wall += previous["wall_s"]
    reruns = (previous or {}).get("rerun_after_fixes", 0) + (len(cases) if previous else 0)
    text = summary_markdown(outcomes, wall, reruns)
    print(text.split("\n\n")[1])
    if args.only:
        print(text)
        return 0
    doc = {"cases": len(outcomes), "clean": sum(o.clean for o in outcomes), "wall_s": round(wall, 1),
           "rerun_after_fixes": reruns,
           "definition": "see benchmarks/hostile_probe.py's docstring", "outcomes": [asdict(o) for o in outcomes]}
    write_json_atomic(doc, RESULTS / "hostile_probe.json")
    write_text_atomic(RESULTS / "hostile_probe.md", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
