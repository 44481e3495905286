"""End-to-end flights against our mock autopilot (a subprocess), both modes and both flavours,
signed and unsigned; the .tlog read by pymavlink's mavlogdump.py, the .rrd by rerun's loader;
link failures; the command line."""

from __future__ import annotations

import gc
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from flight_fixtures import straight_plan
from mavlink_fixtures import scaled_speedup

from linksim.flight.flight_settings import FlightSettings
from linksim.flight.session import FlightError, fly_plan, validate_flight_document
from linksim.flight.mission_builder import MAV_CMD_USER_1
from planner.plan import plan_to_dict

SPEEDUP = 50.0
#: Offboard flight streams setpoints on the slot clock: at K times real time a stall of the
#: bridge of d wall seconds is K d seconds without setpoints, so on a shared 2-core machine the
#: offboard tests run slower than the mission ones (whose vehicle flies by itself). 10, not 20:
#: the load is measured once, before the flight, and this VM's speed also drops for seconds in
#: mid-flight (and before the flight froze the heap, a 0.1 s garbage collection of the test
#: process put a straight plan 12 m off track at 20x in a CI run).
OFFBOARD_SPEEDUP = 10.0
#: Both are the speed-ups of an idle machine: a flight test divides them by the load factor it
#: measures (mavlink_fixtures.scaled_speedup), since at K times real time the bridge must keep
#: up with K times the telemetry and the setpoint clock (a starved 2-core machine measures up to
#: 8, so offboard flights may go down to 2.5x).
MIN_SPEEDUP = 2.0
# The flight tests' time limits only catch hangs: on a starved machine a flight runs as fast as
# the CPU lets the vehicle's clock go, which may be a few times real time.

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def straight_doc():
    return plan_to_dict(straight_plan())


def _env(tmp_path):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([ROOT] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    # the rerun CLI: no analytics, and no config written outside the test's directory
    env.update({"CI": "1", "HOME": str(tmp_path), "XDG_CONFIG_HOME": str(tmp_path / "cfg"),
                "XDG_DATA_HOME": str(tmp_path / "data"), "MAVLINK20": "1"})
    return env


def _checks(doc):
    return {c["id"]: c for c in doc["checks"]}


@pytest.mark.timeout(300)
@pytest.mark.parametrize("mode, flavor, signed", [
    ("mission", "px4", False), ("offboard", "px4", False),
    ("mission", "ardupilot", True), ("offboard", "ardupilot", True),
])
def test_flyable_plan_passes_every_check(tmp_path, straight_doc, mode, flavor, signed):
    key = None
    if signed:
        key = tmp_path / "key.bin"
        key.write_bytes(bytes(range(32)))
    speedup = scaled_speedup(SPEEDUP if mode == "mission" else OFFBOARD_SPEEDUP, MIN_SPEEDUP)
    settings = FlightSettings(mode=mode, flavor=flavor, speedup=speedup, seed=3, signing_key=key,
                              tlog=tmp_path / "flight.tlog", rrd=tmp_path / "flight.rrd")
    doc = fly_plan(straight_doc, settings)
    validate_flight_document(doc)
    failed = [c for c in doc["checks"] if c["verdict"] != "PASS"]
    assert doc["overall"] == "PASS", [(c["id"], c["message"]) for c in failed]
    assert gc.get_freeze_count() == 0  # the heap frozen for the flight is handed back
    N = straight_doc["scenario"]["N1"] + straight_doc["scenario"]["N2"]
    assert len(doc["slots"]) == N
    assert doc["vehicle"]["flavor"] == flavor and doc["vehicle"]["signed"] is signed
    assert doc["mission"]["verified"] and doc["mission"]["differences"] == []
    # 3 items per slot + 2 phase items + takeoff, 2 speeds, run-up, q[0], land (+ ArduPilot's home)
    assert doc["mission"]["items"] == 3 * N + 2 + 6 + (flavor == "ardupilot")
    slot_items = [c for c in doc["schedule"]["slot_commands"] if c["command"] == MAV_CMD_USER_1]
    assert [int(c["params"][0]) for c in slot_items] == list(range(1, N + 1))
    if mode == "mission":
        assert all(c["reported_by"] == "MIS_EXEC" for c in slot_items)
    # the schedule ran on the vehicle's clock, sped up (on a starved machine the vehicle's
    # clock lags the requested rate: it keeps its physics steps and falls behind the wall clock)
    assert doc["timing"]["sim_s"] > straight_doc["scenario"]["T"]
    assert doc["timing"]["speedup_achieved"] > 0.25 * speedup
    if mode == "offboard":  # the bridge sent each slot's USER_1 as a command; the answer is recorded
        assert sum(doc["schedule"]["command_acks"][str(MAV_CMD_USER_1)].values()) == N
    # the Kalman estimate is closer to the plan than GPS noise alone would allow
    assert doc["flown"]["rms_position_error_m"] < settings.gps_noise_h_m


def test_tlog_opens_with_mavlogdump_and_rrd_with_rerun(tmp_path, straight_doc):
    settings = FlightSettings(mode="mission", speedup=scaled_speedup(SPEEDUP, MIN_SPEEDUP),
                              tlog=tmp_path / "f.tlog", rrd=tmp_path / "f.rrd")
    doc = fly_plan(straight_doc, settings)
    assert doc["files"] == {"tlog": str(tmp_path / "f.tlog"), "rrd": str(tmp_path / "f.rrd")}
    env = _env(tmp_path)
    dump = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types",
                           "MISSION_ITEM_INT,MISSION_ACK,GPS_RAW_INT,COMMAND_LONG", str(tmp_path / "f.tlog")],
                          capture_output=True, text=True, timeout=60, env=env)
    assert dump.returncode == 0, dump.stderr
    lines = dump.stdout.splitlines()
    # every item went up and came back down: twice the mission, and twice the operating-area fence
    items = [ln for ln in lines if ": MISSION_ITEM_INT {" in ln]
    assert sum("mission_type : 0" in ln for ln in items) == 2 * doc["mission"]["items"]
    assert sum("mission_type : 1" in ln for ln in items) == 2 * doc["geofence"]["items"]
    assert sum(": MISSION_ACK {" in ln for ln in lines) == 4  # upload and download acks, mission and fence
    assert sum(": GPS_RAW_INT {" in ln for ln in lines) >= doc["telemetry"]["position_samples"]
    assert any(": COMMAND_LONG {" in ln and "command : 400" in ln for ln in lines)  # arm
    # rerun's own loaders: the CLI's verifier and the Python reader
    rerun = [sys.executable, "-m", "rerun_cli"]  # the `rerun` script of rerun-sdk, wherever bin/ is
    subprocess.run([*rerun, "analytics", "disable"], capture_output=True, timeout=60, env=env)
    verify = subprocess.run([*rerun, "rrd", "verify", str(tmp_path / "f.rrd")], capture_output=True,
                            text=True, timeout=60, env=env)
    assert verify.returncode == 0, verify.stderr
    from rerun.chunk import RrdReader

    reader = RrdReader(tmp_path / "f.rrd")
    (entry,) = reader.recordings()
    assert entry.application_id == "covert-relay-flight"
    stats = subprocess.run([*rerun, "rrd", "stats", str(tmp_path / "f.rrd")], capture_output=True,
                           text=True, timeout=60, env=env)
    for entity in ("/world/nodes", "/world/plan/path", "/world/flown/path", "/schedule/P_S",
                   "/margins/covert_eps_ratio", "/world/error_disks/warden", "/checks"):
        assert entity in stats.stdout, entity


def test_wrong_key_unsigned_and_absent_vehicles_fail_cleanly(tmp_path, straight_doc):
    from linksim.flight.geodesy import DEFAULT_ORIGIN, PlanFrame
    from linksim.mock_autopilot.launch import launch_autopilot

    key = tmp_path / "vehicle.key"
    key.write_bytes(bytes(range(32)))
    other = tmp_path / "other.key"
    other.write_bytes(bytes(range(1, 33)))
    lat, lon, _ = PlanFrame(DEFAULT_ORIGIN).to_geodetic(np.asarray(straight_doc["scenario"]["q_I"]))
    with launch_autopilot(signing_key_file=key, speedup=SPEEDUP,
                          extra_args=["--origin", f"{lat:.9f},{lon:.9f},{DEFAULT_ORIGIN.alt_m}"],
                          stderr=subprocess.DEVNULL) as proc:
        url = proc.client_url(0)
        for bridge_key in (other, None):
            settings = FlightSettings(autopilot=url, signing_key=bridge_key, connect_timeout_s=1.5)
            with pytest.raises(FlightError, match="no autopilot HEARTBEAT") as err:
                fly_plan(straight_doc, settings)
            assert "\n" not in str(err.value)
        assert proc.poll() is None  # forged and unsigned traffic did not hurt the vehicle
    with pytest.raises(FlightError, match="no autopilot HEARTBEAT"):
        fly_plan(straight_doc, FlightSettings(autopilot="udpout:127.0.0.1:9", connect_timeout_s=0.5))


def test_external_vehicle_must_have_its_home_at_q_I(tmp_path, straight_doc):
    from linksim.mock_autopilot.launch import launch_autopilot

    with launch_autopilot(speedup=SPEEDUP, stderr=subprocess.DEVNULL) as proc:  # home at the default origin
        settings = FlightSettings(autopilot=proc.client_url(0), connect_timeout_s=5.0)
        with pytest.raises(FlightError, match="home is 350.0 m from the plan's q_I"):
            fly_plan(straight_doc, settings)


def _cli(args, tmp_path, timeout=120):
    return subprocess.run([sys.executable, "-m", "linksim", *args], capture_output=True, text=True,
                          timeout=timeout, env=_env(tmp_path), cwd=tmp_path)


@pytest.mark.timeout(300)
def test_cli_flies_an_infeasible_plan_and_reports_the_failure(tmp_path, sharp_turn_plan):
    """The N = 20 Ben1 plan optimized without an acceleration limit zig-zags near D (turns of
    ~3.5-3.9 m/s²): a 3 m/s² vehicle cannot follow it, and the flight says so; exit code 1, document
    written."""
    from planner.plan import write_plan

    from conftest import SLOW_VEHICLE_ACCEL

    write_plan(sharp_turn_plan, tmp_path / "plan.json")
    speedup = scaled_speedup(OFFBOARD_SPEEDUP, MIN_SPEEDUP)  # `fly` flies offboard by default
    run = _cli(["fly", "plan.json", "--speedup", f"{speedup:g}", "--vehicle-accel", str(SLOW_VEHICLE_ACCEL),
                "-o", "flight.json"], tmp_path, timeout=280)
    assert run.returncode == 1, run.stderr
    assert "flight: FAIL" in run.stdout and "FAIL         tracking" in run.stdout
    doc = json.loads((tmp_path / "flight.json").read_text())
    validate_flight_document(doc)
    assert doc["feasibility"]["waypoints_over_limit"] >= 1
    assert doc["feasibility"]["max_required_accel_mps2"] > doc["feasibility"]["vehicle_accel_mps2"]
    # phase 1 is a straight line, left by metres only where the shaped reference eases phase 2's
    # turns: at its covert cap (r_R = 0) that costs a few per cent of ε (3.4 % measured), a
    # FAIL at the default zero tolerance, never the tens of per cent of phase 2's metres
    assert _checks(doc)["covertness"]["value"] < 1.05


def _energy_in_wind(plan, wind_east_north) -> float:
    """The exact-model energy of the plan's segments flown at their planned ground velocity in a
    mean wind (x east, y north, m/s): the power of the air speed |v - w|, J."""
    from linksim.flight.mission_builder import flight_profile
    from planner.design import propulsion_constants
    from planner.model import propulsion_power

    profile = flight_profile(plan)
    air = profile.segment_directions() * profile.speeds[:, None] - np.asarray(wind_east_north)
    power = propulsion_power(np.linalg.norm(air, axis=1), "exact", **propulsion_constants(plan.scenario))
    return float(np.sum(power * profile.durations))


@pytest.mark.timeout(300)
def test_cli_wind_and_gusts_reach_our_mock(tmp_path):
    """--wind N,E --gust S start our mock in that air: it reports it, and the battery draws the
    power of the air speed (10 m/s of wind from the east against a 7 m/s eastward plan: +14 %
    over the plan's still-air energy, so the energy check FAILs, exit 1)."""
    from planner.plan import write_plan

    plan = straight_plan()
    write_plan(plan, tmp_path / "plan.json")
    speedup = scaled_speedup(OFFBOARD_SPEEDUP, MIN_SPEEDUP)
    run = _cli(["fly", "plan.json", "--wind", "0,-10", "--gust", "0.5", "--speedup", f"{speedup:g}",
                "--seed", "4", "-o", "flight.json"], tmp_path, timeout=280)
    assert run.returncode == 1, (run.stdout, run.stderr)
    doc = json.loads((tmp_path / "flight.json").read_text())
    validate_flight_document(doc)
    env = doc["vehicle"]["environment"]
    assert (env["wind_north"], env["wind_east"], env["gust_std"]) == (0.0, -10.0, 0.5)
    assert (doc["settings"]["wind_north_mps"], doc["settings"]["wind_east_mps"], doc["settings"]["gust_mps"]) \
        == (0.0, -10.0, 0.5)
    energy = _checks(doc)["energy"]
    assert energy["verdict"] == "FAIL" and energy["value"] > 1.1 * energy["reference"]
    # what the air speed costs, to 2 % (measured: 0.05 % at 8 m/s; a loaded machine's stalls
    # of the setpoint stream add some hovering)
    assert energy["value"] == pytest.approx(_energy_in_wind(plan, (-10.0, 0.0)), rel=0.02)
    # a mean wind does not move a vehicle that holds its ground velocity; gusts of 0.5 m/s little
    assert _checks(doc)["tracking"]["verdict"] == "PASS"


@pytest.mark.timeout(600)
def test_a_plan_with_r_R_is_covert_as_flown_and_the_same_plan_without_it_is_not():
    """The default scenario (N = 100) solved with r_R = 5 m, flown offboard on our mock in calm
    air with the default GPS noise: every check PASSes at zero covert tolerance, the flown relay
    well inside its 5 m disk. Solved with r_R = 0 and flown the same way (negative control), the
    plan at its covert cap FAILs covertness and nothing else. Both at a_max = 4 m/s², which our
    5 m/s² vehicle tracks within about a metre (at a_max = 5 the reference is shaped 4 m from
    the plan's points, README)."""
    from planner.scenario import build_scenario
    from planner.plan import solve_plan

    settings = FlightSettings(speedup=scaled_speedup(OFFBOARD_SPEEDUP, MIN_SPEEDUP), seed=3)
    assert settings.tolerances.covert_rtol == 0.0
    docs = {}
    for r_R in (5.0, 0.0):
        plan = solve_plan(build_scenario(overrides=("a_max=4", f"r_R={r_R:g}")), "prop")
        docs[r_R] = fly_plan(plan_to_dict(plan), settings)
        validate_flight_document(docs[r_R])
    robust, plain = _checks(docs[5.0]), _checks(docs[0.0])
    assert docs[5.0]["overall"] == "PASS", [(c["id"], c["message"]) for c in robust.values() if c["verdict"] != "PASS"]
    assert robust["tracking"]["tolerance_source"] == "r_R" and robust["tracking"]["value"] < 5.0
    assert robust["covertness"]["value"] <= 1.0
    assert plain["covertness"]["verdict"] == "FAIL" and plain["covertness"]["value"] > 1.0
    assert [cid for cid, c in plain.items() if c["verdict"] != "PASS"] == ["covertness"]


@pytest.mark.timeout(300)
def test_a_flight_in_gusts_outside_the_plans_r_R_fails_tracking_with_the_slots_named():
    """The straight plan declaring a relay error radius of 1 m, flown in gusts of 3 m/s (the
    mock's turbulence moves it metres off its path): outside r_R, so tracking FAILs and names
    the slots; position_m (left at 5 m, or widened) does not excuse it."""
    from dataclasses import replace

    plan = straight_plan()
    plan = replace(plan, scenario=plan.scenario.replace(r_R=1.0))
    settings = FlightSettings(speedup=scaled_speedup(OFFBOARD_SPEEDUP, MIN_SPEEDUP), seed=5, gust_mps=3.0,
                              tolerances={"position_m": 50.0})
    doc = fly_plan(plan_to_dict(plan), settings)
    validate_flight_document(doc)
    tracking = _checks(doc)["tracking"]
    assert tracking["verdict"] == "FAIL" and tracking["tolerance"] == 1.0 and tracking["tolerance_source"] == "r_R"
    outside = tracking["slots_outside"]
    assert outside and tracking["worst_slot"] in outside
    assert f"outside r_R: {outside[0]}" in tracking["message"]
    assert [r["slot"] for r in doc["slots"] if r["position_margin_m"] < 0] == outside
    assert doc["vehicle"]["environment"]["gust_std"] == 3.0


@pytest.mark.parametrize("args, fragment", [
    ("fly absent.json", "no such plan file"),
    ("fly bad.json", "not valid JSON"),
    ("fly plan.json --origin 95,8", "latitude"),
    ("fly plan.json --signing-key absent.key", "absent.key"),
    ("fly plan.json --signing-key short.key", "32 raw bytes"),
    ("fly plan.json --tolerance nonsense=1", "unknown name"),
    ("fly plan.json --tolerance position_m=-1", "position_m"),
    ("fly plan.json --speedup 0", "speedup"),
    ("fly plan.json --wind 6", "--wind '6'"),
    ("fly plan.json --wind 6,x", "--wind '6,x'"),
    ("fly plan.json --wind nan,2", "wind_north_mps must be a finite number"),
    ("fly plan.json --wind 30,2", "above 30 m/s"),
    ("fly plan.json --gust -1", "gust_mps"),
    ("fly plan.json --gust inf", "gust_mps"),
    ("fly plan.json --wind 6,2 --autopilot udpin:127.0.0.1:14540", "external simulator"),
    ("fly plan.json --gust 3 --autopilot udpin:127.0.0.1:14540", "external simulator"),
    ("export-qgc absent.json -o x.plan", "no such plan file"),
    ("import-qgc bad.json", "not a QGroundControl plan"),
])
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, straight_doc, args, fragment):
    (tmp_path / "plan.json").write_text(json.dumps(straight_doc))
    (tmp_path / "bad.json").write_text("{\"fileType\": 3")
    if args.startswith("import-qgc"):
        (tmp_path / "bad.json").write_text("{\"fileType\": 3}")
    (tmp_path / "short.key").write_bytes(b"123")
    run = _cli(args.split(), tmp_path, timeout=60)
    assert run.returncode == 2, (run.stdout, run.stderr)
    assert fragment in run.stderr and run.stderr.count("\n") == 1 and "Traceback" not in run.stderr


def test_cli_qgc_export_import_round_trip(tmp_path, straight_doc):
    (tmp_path / "plan.json").write_text(json.dumps(straight_doc))
    run = _cli(["export-qgc", "plan.json", "-o", "relay.plan", "--origin=-33.9,151.2,20"], tmp_path)
    assert run.returncode == 0, run.stderr
    run = _cli(["import-qgc", "relay.plan", "--origin=-33.9,151.2,20", "-o", "sched.json"], tmp_path)
    assert run.returncode == 0, run.stderr
    sched = json.loads((tmp_path / "sched.json").read_text())
    np.testing.assert_allclose(sched["waypoints"], straight_doc["waypoints"], atol=0.012)
    assert sched["P_S"] == straight_doc["P_S"] and sched["P_R"] == straight_doc["P_R"]
    assert sched["alpha"] == straight_doc["alpha"]


@pytest.mark.timeout(300)
def test_mission_flight_through_a_lossy_link(tmp_path, straight_doc):
    """10 % of the datagrams lost, some duplicated and reordered, in both directions: the upload,
    the verification by download and the flight still complete, and the flown path passes."""
    from mavlink_fixtures import FaultModel, FaultyRelay

    from linksim.flight.geodesy import DEFAULT_ORIGIN, PlanFrame
    from linksim.mock_autopilot.launch import launch_autopilot

    lat, lon, _ = PlanFrame(DEFAULT_ORIGIN).to_geodetic(np.asarray(straight_doc["scenario"]["q_I"]))
    plan_file = tmp_path / "plan.json"
    plan_file.write_text(json.dumps(straight_doc))
    faults = FaultModel(drop=0.10, duplicate=0.05, reorder=0.05)
    with launch_autopilot(speedup=scaled_speedup(20.0, MIN_SPEEDUP), stderr=subprocess.DEVNULL, extra_args=[
            "--origin", f"{lat:.9f},{lon:.9f},{DEFAULT_ORIGIN.alt_m}", "--plan", str(plan_file),
            "--gps-noise", "0.5,0.8", "--mission-timeout", "0.1"]) as proc, \
            FaultyRelay(proc.ports[0], uplink=faults, downlink=faults, seed=11) as relay:
        settings = FlightSettings(autopilot=relay.client_url, mode="mission", mission_item_timeout_s=0.1,
                                  command_timeout_s=10.0)
        doc = fly_plan(straight_doc, settings)
        assert relay.up["dropped"] > 10 and relay.down["dropped"] > 100
    checks = _checks(doc)
    assert doc["mission"]["verified"]
    for cid in ("tracking", "timing", "endpoint", "energy", "covertness", "secrecy", "rate_avg"):
        assert checks[cid]["verdict"] == "PASS", checks[cid]
    # a slot whose three reports were all lost leaves the schedule unverified, never failed
    assert checks["schedule"]["verdict"] in ("PASS", "INCONCLUSIVE")


def test_cli_no_vehicle_is_inconclusive_exit_3(tmp_path, straight_doc):
    (tmp_path / "plan.json").write_text(json.dumps(straight_doc))
    run = _cli(["fly", "plan.json", "--autopilot", "udpout:127.0.0.1:9", "--connect-timeout", "1",
                "-o", "flight.json"], tmp_path, timeout=60)
    assert run.returncode == 3, (run.stdout, run.stderr)
    assert "flight not completed" in run.stderr and "no autopilot HEARTBEAT" in run.stderr
    assert run.stderr.count("\n") == 1 and not (tmp_path / "flight.json").exists()


def test_frozen_heap_keeps_old_objects_out_of_collections_and_hands_them_back():
    from linksim.flight.session import frozen_heap

    assert gc.get_freeze_count() == 0
    with frozen_heap():
        assert gc.get_freeze_count() > 0  # what lived before the block is out of the passes
        cycle = []
        cycle.append(cycle)  # garbage made inside the block is still collected
        del cycle
        assert gc.collect() >= 1
    assert gc.get_freeze_count() == 0


@pytest.mark.parametrize("values, fragment", [
    ({"wind_north_mps": 25.0, "wind_east_mps": 20.0}, "above 30 m/s"),
    ({"wind_east_mps": float("inf")}, "wind_east_mps must be a finite number"),
    ({"gust_mps": -0.5}, "gust_mps"),
    ({"gust_mps": 12.0}, "at most 10 m/s"),
    ({"gust_mps": 3.0, "autopilot": "udpin:127.0.0.1:14540"}, "simulator's setting"),
    ({"wind_north_mps": 6.0, "autopilot": "udpin:127.0.0.1:14540"}, "simulator's setting"),
])
def test_air_settings_are_validated_in_one_line(values, fragment):
    from linksim.flight.flight_settings import FlightSettings as Settings, FlightSettingsError

    with pytest.raises(FlightSettingsError, match=fragment) as err:
        Settings.from_mapping(values)
    assert "\n" not in str(err.value)


def test_air_settings_become_the_mocks_arguments():
    assert FlightSettings().mock_air_arguments() == []
    air = FlightSettings.from_mapping({"wind_north_mps": 6, "wind_east_mps": 2, "gust_mps": 3})
    assert air.mock_air_arguments() == ["--wind", "6.0,2.0", "--gust", "3.0"]
    assert FlightSettings(autopilot="udpin:127.0.0.1:14540").mock_air_arguments() == []
