"""``python -m linksim autopilot`` as a process: ready line, clean exit on SIGINT and SIGTERM
(stopped by PID, bounded waits), one-line errors with exit code 2, scenario-derived limits and
the event log file."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from linksim.mavproto.dialect import mavlink
from linksim.mock_autopilot.launch import launch_autopilot
from linksim.mock_autopilot.settings import PX4_SITL_URLS, AutopilotSettings
from tests.mavlink_fixtures import GroundStation

M = mavlink


@pytest.mark.timeout(60)
@pytest.mark.parametrize("sig", (signal.SIGINT, signal.SIGTERM))
def test_subprocess_answers_and_exits_cleanly_on_signal(sig):
    proc = launch_autopilot(["udpin:127.0.0.1:0"], speedup=10.0)
    try:
        assert proc.ready["pid"] == proc.pid and proc.ports[0] > 0
        gs = GroundStation(proc.client_url())
        try:
            hb = gs.wait_heartbeat(5)
            assert hb.autopilot == M.MAV_AUTOPILOT_PX4
            assert gs.arm() == M.MAV_RESULT_ACCEPTED
        finally:
            gs.close()
        code = proc.stop(timeout=10, sig=sig)
    finally:
        if proc.poll() is None:
            proc.process.kill()
            proc.process.wait(5)
    assert code == 0
    assert proc.stopped["signal"] == sig.name and proc.stopped["armed"] is True
    assert proc.stopped["sim_time"] > 0


BAD = [
    (["--url", "nonsense"], "connection string 'nonsense'"),
    (["--url", "udpin:127.0.0.1:99999"], "port 0-65535"),
    (["--speedup", "-3"], "speedup"),
    (["--signing-key", "/no/such/key"], "no such signing key file"),
    (["--origin", "1,2"], "LAT,LON,ALT"),
    (["--gps-noise", "a,b"], "--gps-noise"),
    (["--scenario", "/no/such.toml"], "no such scenario file"),
    (["--mission-retries", "-1"], "max_retries"),
    (["--events", "/no/such/dir/ev.jsonl"], "events file"),
]


@pytest.mark.timeout(120)
@pytest.mark.parametrize("args,needle", BAD)
def test_bad_input_is_one_line_and_exit_2(args, needle):
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    run = subprocess.run([sys.executable, "-m", "linksim", "autopilot", "--url", "udpin:127.0.0.1:0", *args],
                         capture_output=True, text=True, timeout=60, env=env)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], run.stderr
    assert "Traceback" not in run.stderr and run.stdout == ""


@pytest.mark.timeout(60)
def test_scenario_limits_and_event_log(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text("V_max = 12.0\nH = 40.0\n")
    events = tmp_path / "events.jsonl"
    with launch_autopilot(["udpin:127.0.0.1:0"], flavor="ardupilot", speedup=10.0,
                          extra_args=["--scenario", scenario, "--events", events]) as proc:
        gs = GroundStation(proc.client_url())
        try:
            gs.wait_heartbeat(5)
            gs.send(M.MAVLink_param_request_read_message(1, 1, b"PILOT_TKOFF_ALT", -1))
            assert gs.wait("PARAM_VALUE", 3, lambda m: m.param_id == "PILOT_TKOFF_ALT").param_value == 4000.0
            gs.send(M.MAVLink_param_request_read_message(1, 1, b"WPNAV_SPEED", -1))
            assert gs.wait("PARAM_VALUE", 3, lambda m: m.param_id == "WPNAV_SPEED").param_value == 1000.0
            assert gs.arm() == 0
        finally:
            gs.close()
    lines = [json.loads(line) for line in events.read_text().splitlines()]
    assert lines[0]["kind"] == "started" and lines[0]["flavor"] == "ardupilot"
    assert any(e["kind"] == "armed" for e in lines) and lines[-1]["kind"] == "stopped"


def test_default_links_are_the_px4_sitl_ports():
    assert AutopilotSettings().all_urls == PX4_SITL_URLS == ("udpout:127.0.0.1:14540", "udpout:127.0.0.1:14550")
    assert AutopilotSettings(unsigned_urls=("udpin:127.0.0.1:0",)).all_urls == ("udpin:127.0.0.1:0",)
    with pytest.raises(ValueError, match="flavor"):
        AutopilotSettings(flavor="inav")


def test_importing_after_a_mavlink1_mavutil_is_refused_clearly():
    """MAVLINK20 must be set before pymavlink.mavutil is first imported; the package does it,
    and refuses (ImportError naming the fix) if mavutil was already loaded for MAVLink 1."""
    env = {k: v for k, v in os.environ.items() if k != "MAVLINK20"}
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[1])
    ok = subprocess.run([sys.executable, "-c", "import linksim.mock_autopilot; from pymavlink import mavutil; print(mavutil.mavlink.WIRE_PROTOCOL_VERSION)"],
                        capture_output=True, text=True, timeout=60, env=env)
    assert ok.returncode == 0 and ok.stdout.strip() == "2.0"
    bad = subprocess.run([sys.executable, "-c", "from pymavlink import mavutil; import linksim.mock_autopilot"],
                         capture_output=True, text=True, timeout=60, env=env)
    assert bad.returncode != 0 and "MAVLINK20=1" in bad.stderr
