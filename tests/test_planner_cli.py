"""The planner's command line: main job, help, bad input, optimal T."""

import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from planner.cli import main
from planner.plan import load_plan

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args, timeout=120):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "planner", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, env=env)


def test_solve_writes_a_valid_plan(tmp_path):
    out = tmp_path / "plan.json"
    res = run_cli("solve", "--set", "N1=8", "--set", "N2=8", "--scheme", "ben1", "-o", str(out))
    assert res.returncode == 0, res.stderr
    assert "ben1: φ =" in res.stdout and "AO iterations" in res.stdout
    plan = load_plan(out)
    assert plan.scheme == "ben1" and plan.scenario.N1 == 8
    check = run_cli("check", str(out))
    assert check.returncode == 0 and check.stdout.startswith("PASS")


def test_check_fails_a_tampered_plan(tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert main(["solve", "--set", "N1=6", "--set", "N2=6", "--scheme", "ben2", "-o", str(out)]) == 0
    doc = json.loads(out.read_text())
    doc["P_S"][0] = doc["metrics"]["claims"]["covert_cap"][0] * 2
    out.write_text(json.dumps(doc))
    assert main(["check", str(out)]) == 2  # refused: edited after it was solved
    assert "plan edited after it was solved" in capsys.readouterr().err
    assert main(["check", "--allow-edited", str(out)]) == 1
    text = capsys.readouterr().out
    assert "FAIL covert (P2b): slot 1" in text


@pytest.mark.parametrize("args, needle", [
    (["solve", "--set", "eps=1.5"], "key 'eps': must lie in (0, 1)"),
    (["solve", "--set", "Nx=3"], "key 'Nx': unknown key"),
    (["solve", "missing.toml"], "missing.toml: no such scenario file"),
    (["solve", "--set", "T=5"], "cannot be flown within T = 5 s"),
    (["solve", "--ben1-alpha", "1.2"], "--ben1-alpha"),
    (["check", "nowhere.json"], "nowhere.json: no such plan file"),
])
def test_bad_input_exits_2_with_one_line(args, needle, tmp_path):
    res = run_cli(*args, "-o", str(tmp_path / "p.json")) if args[0] == "solve" else run_cli(*args)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], res.stderr
    assert "Traceback" not in res.stderr
    assert not (tmp_path / "p.json").exists()


def test_help_describes_every_option():
    top = run_cli("--help")
    assert top.returncode == 0 and "solve" in top.stdout and "check" in top.stdout
    solve = run_cli("solve", "--help").stdout
    for option in ("--scheme", "--set", "--energy", "--optimize-T", "--T-range", "--power", "-o"):
        assert option in solve


@pytest.mark.parametrize("benchmark", ["planner_speed", "planner_quality"])
def test_the_planner_benchmarks_refuse_bad_outputs_in_one_line(benchmark, tmp_path, capsys):
    """The benchmarks live in ``benchmarks/`` (``python -m benchmarks.NAME``), not in the planner."""
    main_of = importlib.import_module(f"benchmarks.{benchmark}").main
    for argv, needle in ((["--results-dir", "/proc/x"], "/proc/x: cannot write"),
                         (["--baseline", str(tmp_path)], "is not a checkout of this project")):
        with pytest.raises(SystemExit) as stop:
            main_of(argv)
        err = capsys.readouterr().err.strip().splitlines()
        assert stop.value.code == 2 and len(err) == 1 and needle in err[0], err
    assert list(tmp_path.iterdir()) == []


def test_optimize_T_returns_the_best_of_its_curve(tmp_path):
    out = tmp_path / "plan.json"
    assert main(["solve", "--set", "N1=6", "--set", "N2=6", "--scheme", "ben2", "--optimize-T",
                 "--T-range", "20", "160", "--T-points", "5", "-o", str(out)]) == 0
    plan = load_plan(out)
    curve = [p for p in plan.T_curve if p["cse"] is not None]
    assert len(curve) >= 5
    best = max(curve, key=lambda p: p["cse"])
    assert plan.scenario.T == pytest.approx(best["T"])
    assert plan.evaluation().cse == pytest.approx(best["cse"])
    # φ(T) rises then falls (the paper's Fig. 6): the best T is inside the range
    assert 20 < best["T"] < 160


@pytest.mark.parametrize("T_range, n_grid", [((160.0, 20.0), 5), ((0.0, 100.0), 5), ((20.0, 160.0), 1)])
def test_a_period_search_from_python_is_checked_before_any_solve(T_range, n_grid):
    """The CLI checks --T-range and --T-points; a PeriodSearch built in Python is checked by the
    search itself, before it solves anything."""
    from planner.scenario import ScenarioError, build_scenario
    from planner.solvers.flight_period import PeriodSearch, optimize_flight_period

    scenario = build_scenario(overrides=("N1=6", "N2=6"))
    with pytest.raises(ScenarioError, match=r"^--T-range: need 0 < LO < HI"):
        optimize_flight_period(scenario, "ben2", PeriodSearch(T_range=T_range, n_grid=n_grid))


def test_scenario_command_prints_resolved_toml(capsys, tmp_path):
    assert main(["scenario", "--set", "eps=0.02"]) == 0
    text = capsys.readouterr().out
    assert "eps = 0.02" in text and 'energy_model = "paper"' in text
    path = tmp_path / "s.toml"
    path.write_text(text)
    from planner.scenario import build_scenario
    assert build_scenario(path).eps == 0.02
