"""Start-up: ``python -m linksim check`` loads only what a check uses (no MAVLink stack, no flight
package or mock autopilot, no plotting, no convex solver or scipy optimizer, no cluster, no rerun,
no progress bar off a terminal), and ``python -m planner solve`` no plotting and nothing of the
link simulator or the verifier.

Each command runs in a fresh interpreter exactly as ``python -m`` runs it; the probe then lists
which of the heavy modules are in ``sys.modules``. Negative controls plant an import before the
command: a module of ours that is known to load pymavlink, or the plotting library itself.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from montecarlo_fixtures import small_plan_doc  # noqa: F401  (session fixture)

from foundation.io import write_json_atomic

ROOT = Path(__file__).resolve().parent.parent

#: Modules a Monte-Carlo check must not import.
CHECK_UNUSED = ("pymavlink", "mavsdk", "linksim.flight", "linksim.mock_autopilot", "linksim.mavproto", "matplotlib",
                "cvxpy", "clarabel", "dask", "rerun", "verify", "scipy.optimize", "tqdm")
#: Modules the planner's solve must not import.
SOLVE_UNUSED = ("pymavlink", "mavsdk", "matplotlib", "linksim", "verify", "dask", "rerun")

#: Runs ``python -m sys.argv[1] ...`` in this process after importing ``sys.argv[2]`` (if not
#: empty), then prints its exit code and which of the modules ``sys.argv[3]`` (JSON) are loaded.
_RUN = r"""
import importlib, json, runpy, sys
package, preload, watched = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
if preload:
    importlib.import_module(preload)
sys.argv = [package, *sys.argv[4:]]
code = 0
try:
    runpy.run_module(package, run_name="__main__", alter_sys=True)
except SystemExit as stop:
    code = stop.code
print(json.dumps({"exit": code, "loaded": sorted(name for name in watched if name in sys.modules)}))
"""


def _loaded(package: str, preload: str, watched: tuple[str, ...], args: list[str], cwd: Path) -> dict:
    """Exit code and loaded modules of ``python -m package args`` in a fresh interpreter."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-c", _RUN, package, preload, json.dumps(watched), *args],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("preload, expected", [
    ("", []),
    # negative controls: the probe sees a MAVLink stack and plotting once something loads them
    ("linksim.mavproto.dialect", ["linksim.mavproto", "pymavlink"]),
    ("matplotlib.pyplot", ["matplotlib"]),
])
def test_check_command_imports_only_what_a_check_uses(small_plan_doc, tmp_path, preload, expected):
    plan = write_json_atomic(small_plan_doc, tmp_path / "plan.json")
    result = _loaded("linksim", preload, CHECK_UNUSED,
                     ["check", str(plan), "--trials", "1000", "-q", "-o", str(tmp_path / "check.json")], tmp_path)
    assert result["exit"] in (0, 1, 3)
    assert (tmp_path / "check.json").exists()
    assert result["loaded"] == expected


@pytest.mark.parametrize("preload, expected", [
    ("", []),
    ("linksim.mavproto.dialect", ["linksim", "pymavlink"]),  # negative control
])
def test_planner_solve_imports_no_plotting_simulator_or_verifier(tmp_path, preload, expected):
    result = _loaded("planner", preload, SOLVE_UNUSED,
                     ["solve", "--set", "N1=10", "--set", "N2=10", "-o", str(tmp_path / "plan.json")], tmp_path)
    assert result["exit"] == 0
    assert (tmp_path / "plan.json").exists()
    assert result["loaded"] == expected
