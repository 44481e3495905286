"""``python -m linksim check`` loads only what a check uses: no MAVLink stack, no flight
package, no plotting, no dask, no rerun."""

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

#: Top-level packages a Monte-Carlo check must not import.
UNUSED = ("pymavlink", "mavsdk", "linksim.flight", "linksim.mock_autopilot", "matplotlib", "dask", "rerun")

#: Runs ``python -m linksim check`` in this process after importing ``sys.argv[1]`` (if not
#: empty), then prints which of UNUSED are loaded.
_RUN = r"""
import importlib, json, runpy, sys
preload, unused = sys.argv[1], json.loads(sys.argv[2])
if preload:
    importlib.import_module(preload)
sys.argv = ["linksim", "check", *sys.argv[3:]]
try:
    runpy.run_module("linksim", run_name="__main__", alter_sys=True)
except SystemExit as stop:
    code = stop.code
loaded = sorted(name for name in unused if name in sys.modules)
print(json.dumps({"exit": code, "loaded": loaded}))
"""


@pytest.mark.parametrize("preload, expected", [
    ("", []),
    ("pymavlink.mavutil", ["pymavlink"]),  # negative control: the probe sees a MAVLink stack once loaded
    ("matplotlib.pyplot", ["matplotlib"]),
])
def test_check_command_imports_no_mavlink_flight_plotting_or_cluster(small_plan_doc, tmp_path, preload, expected):
    plan = write_json_atomic(small_plan_doc, tmp_path / "plan.json")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-c", _RUN, preload, json.dumps(UNUSED), str(plan), "--trials", "1000",
                           "-q", "-o", str(tmp_path / "check.json")],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["exit"] in (0, 1, 3), proc.stderr
    assert (tmp_path / "check.json").exists()
    assert result["loaded"] == expected
