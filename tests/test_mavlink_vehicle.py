"""The vehicle model and navigator of the mock autopilot, without any MAVLink: limits, climb,
determinism, noise, energy from the planner's propulsion model, projection, mission timing."""

import math

import numpy as np
import pytest

from linksim.mavproto import mission_items as ms
from linksim.mock_autopilot.mission_server import MissionStore
from linksim.mavproto.local_frame import PX4_SITL_HOME, Origin, deg_e7, global_from_ned, ned_from_global
from linksim.mavproto.local_frame import parse_home as parse_origin  # the mock's --origin: ALT required
from linksim.mavproto.modes import Behaviour, Flavor, ModeTable, px4_custom_mode
from linksim.mock_autopilot.navigator import COMPLETE, NavParameters, Navigator
from linksim.flight.autopilot_vehicle import Propulsion, power_curve
from linksim.mock_autopilot.power import DEFAULT_POWER, PowerCurve
from linksim.mock_autopilot.vehicle import Environment, Setpoint, Vehicle, VehicleLimits
from planner.design import propulsion_constants
from planner.model import propulsion_power
from planner.scenario import DEFAULT


def fly(vehicle, setpoint, seconds):
    for _ in range(int(round(seconds / vehicle.dt))):
        vehicle.step(setpoint)
    vehicle.settle_energy()


def airborne(limits=VehicleLimits(), env=Environment(), seed=0, alt=20.0):
    v = Vehicle(limits, env, seed=seed)
    v.armed = True
    fly(v, Setpoint("goto", 0.0, 0.0, -alt, speed=0.0), alt / limits.climb_rate + 5)
    return v


def test_speed_and_acceleration_limits():
    lim = VehicleLimits(v_max=12.0, a_max=3.0)
    v = airborne(lim)
    speeds, accels = [], []
    prev = 0.0
    for _ in range(600):  # 12 s towards a far point at a commanded 30 m/s
        v.step(Setpoint("goto", 1000.0, 0.0, -20.0, speed=30.0, stop=False))
        s = math.hypot(v.vn, v.ve)
        speeds.append(s)
        accels.append((s - prev) / v.dt)
        prev = s
    assert max(speeds) == pytest.approx(12.0, abs=1e-9)  # capped by V_max, not the command
    assert max(accels) <= 3.0 + 1e-9
    # reaching 12 m/s at 3 m/s² takes 4 s
    assert speeds[int(3.9 / v.dt)] < 12.0 and speeds[int(4.1 / v.dt)] == pytest.approx(12.0)


def test_goto_stops_on_the_point_and_climb_rate_is_limited():
    lim = VehicleLimits(climb_rate=4.0)
    v = Vehicle(lim)
    v.armed = True
    vz = []
    for _ in range(200):
        v.step(Setpoint("goto", 0.0, 0.0, -30.0, speed=0.0))
        vz.append(-v.vd)
    assert not v.landed and max(vz) <= 4.0 + 1e-9
    fly(v, Setpoint("goto", 0.0, 0.0, -30.0, speed=0.0), 10)
    assert -v.down == pytest.approx(30.0, abs=0.05)
    fly(v, Setpoint("goto", 50.0, 20.0, -30.0, speed=8.0, stop=True), 20)
    assert math.hypot(v.north - 50.0, v.east - 20.0) < 0.05 and math.hypot(v.vn, v.ve) < 0.05


def test_disarmed_vehicle_stays_on_the_ground():
    v = Vehicle()
    fly(v, Setpoint("goto", 10.0, 0.0, -10.0), 5)
    assert v.landed and (v.north, v.east, v.down) == (0.0, 0.0, 0.0) and v.energy_j == 0.0


def test_deterministic_under_seed_and_noise_statistics():
    env = Environment(gust_std=1.0, gps_noise_h=2.0, gps_noise_v=3.0)

    def run(seed):
        v = airborne(env=env, seed=seed)
        track, fixes = [], []
        for _ in range(3000):
            v.step(Setpoint("goto", 300.0, 0.0, -20.0, speed=10.0, stop=False))
            track.append((v.north, v.east))
            fixes.append((v.gps.north - v.north, v.gps.east - v.east, v.gps.down - v.down))
        return np.array(track), np.array(fixes)

    a, fa = run(5)
    b, fb = run(5)
    c, _ = run(6)
    assert np.array_equal(a, b) and np.array_equal(fa, fb)  # same seed: bit-identical
    assert not np.array_equal(a, c)  # another seed: another turbulence
    # GPS fixes at 10 Hz are held between samples: use distinct ones
    fixes = fa[:: int(round(0.1 / 0.02))]
    assert np.std(fixes[:, 0]) == pytest.approx(2.0, rel=0.15)
    assert np.std(fixes[:, 2]) == pytest.approx(3.0, rel=0.15)
    # turbulence moves the vehicle off the straight line east = 0
    assert np.max(np.abs(a[:, 1])) > 0.1


def test_battery_energy_is_the_planner_propulsion_power_integral():
    consts = propulsion_constants(DEFAULT)
    v = airborne()
    e0 = v.energy_j
    fly(v, Setpoint("goto", v.north, v.east, v.down, speed=0.0), 10.0)  # hover 10 s
    hover = float(propulsion_power(0.0, "exact", **consts))
    assert (v.energy_j - e0) == pytest.approx(10.0 * hover, rel=1e-6)
    assert hover == pytest.approx(168.48, abs=0.01)  # docs/model.md §5 check value P(0)
    # cruise at 10 m/s into a 4 m/s head wind: power at 14 m/s air speed
    v = airborne(env=Environment(wind_north=-4.0))
    fly(v, Setpoint("goto", 5000.0, 0.0, -20.0, speed=10.0, stop=False), 10.0)  # reach 10 m/s
    e1 = v.energy_j
    fly(v, Setpoint("goto", 5000.0, 0.0, -20.0, speed=10.0, stop=False), 5.0)
    assert v.airspeed == pytest.approx(14.0, abs=1e-9)
    assert (v.energy_j - e1) == pytest.approx(5.0 * float(propulsion_power(14.0, "exact", **consts)), rel=1e-6)
    assert v.charge_c > 0 and 0 < v.battery.remaining(v.energy_j) < 1


def test_default_power_curve_is_the_planner_power_sampled():
    """The mock's default power (a sampled curve: linksim.mock_autopilot has no power formula) is the
    planner's exact model at the paper's constants, to 1e-9 between the samples."""
    fresh = PowerCurve.from_dict(power_curve(Propulsion()))
    # equal samples, to the last bits numpy's pow differs in between versions (18 of 1001 samples
    # 1e-12 apart): a stale file, from another model or constant, is off by far more
    assert DEFAULT_POWER.name == fresh.name and DEFAULT_POWER.speeds == fresh.speeds
    for column in ("power_w", "slope"):
        assert np.allclose(getattr(DEFAULT_POWER, column), getattr(fresh, column), rtol=1e-14, atol=0), \
            "default_power_curve.json is stale: rewrite it as linksim/mock_autopilot/power.py says"
    speeds = np.linspace(0.0, 100.0, 100_001)
    exact = Propulsion().power(speeds)
    assert np.max(np.abs(DEFAULT_POWER.power(speeds) / exact - 1.0)) < 1e-9
    assert Propulsion.parse(Propulsion.from_scenario(DEFAULT).spec()) == Propulsion()


def test_paper_model_can_be_selected_and_settings_are_validated():
    v = airborne()
    v.propulsion = Propulsion(model="paper")
    fly(v, Setpoint("goto", 5000.0, 0.0, -20.0, speed=10.0, stop=False), 3.0)
    assert math.isfinite(v.energy_j)
    with pytest.raises(ValueError, match="v_max"):
        VehicleLimits(v_max=0.0)
    with pytest.raises(ValueError, match="gps_noise_h"):
        Environment(gps_noise_h=-1.0)
    with pytest.raises(ValueError, match="propulsion model"):
        Propulsion(model="magic")


def test_projection_round_trip_and_distances():
    o = PX4_SITL_HOME
    north, east = np.array([0.0, 350.0, -120.0, 700.0]), np.array([0.0, 200.0, 500.0, -30.0])
    lat, lon = global_from_ned(north, east, o)
    n2, e2 = ned_from_global(lat, lon, o)
    assert np.allclose(n2, north, atol=1e-6) and np.allclose(e2, east, atol=1e-6)
    # 1 degree of latitude on a 6371 km sphere
    n, _ = ned_from_global(o.lat + 1.0, o.lon, o)
    assert n == pytest.approx(math.radians(1.0) * 6_371_000.0, rel=1e-9)
    assert deg_e7(47.39774249) == 473977425  # round(), not int()
    assert parse_origin("1.5, 2.5, 100") == Origin(1.5, 2.5, 100.0)
    with pytest.raises(ValueError, match="LAT,LON,ALT"):
        parse_origin("1,2")
    with pytest.raises(ValueError, match="latitude"):
        Origin(95.0, 0.0, 0.0)


def test_mode_encodings_are_the_firmware_ones():
    px4, ap = ModeTable(Flavor.PX4), ModeTable(Flavor.ARDUPILOT)
    assert px4.modes["AUTO_MISSION"].custom_mode == (4 << 16) | (4 << 24) == px4_custom_mode(4, 4)
    assert px4.modes["OFFBOARD"].custom_mode == 6 << 16
    # MAVSDK's PX4 mission start: DO_SET_MODE p1 = 129, p2 = 4 (AUTO), p3 = 4 (MISSION)
    assert px4.from_do_set_mode(129, 4, 4).name == "AUTO_MISSION"
    assert px4.from_do_set_mode(1, 1, 0) is None  # MANUAL needs RC
    assert ap.from_do_set_mode(1, 3, 0).name == "AUTO" and ap.from_do_set_mode(1, 4, 0).name == "GUIDED"
    assert ap.modes["RTL"].custom_mode == 6 and ap.modes["LAND"].custom_mode == 9
    assert ap.from_do_set_mode(1, 1, 0) is None  # ACRO


def item(seq, command, frame=ms.mavlink.MAV_FRAME_MISSION, p=(0.0, 0.0, 0.0, 0.0), x=0, y=0, z=0.0):
    return ms.MissionItem(seq, frame, command, 0, 1, *p, x, y, z)


def local_wp(seq, north, east, alt, hold=0.0):
    return item(seq, ms.NAV_WAYPOINT, ms.mavlink.MAV_FRAME_LOCAL_NED, (hold, 0.0, 0.0, 0.0),
                round(north * 1e4), round(east * 1e4), -alt)


def test_navigator_flies_a_timed_mission_and_records_immediate_items():
    """Legs flown at DO_CHANGE_SPEED speeds take length / speed (up to the acceleration
    transients), and USER items are recorded with the simulated time they executed at."""
    v = Vehicle(VehicleLimits(v_max=20.0, a_max=8.0), seed=0)
    store = MissionStore()
    store.replace([
        local_wp(0, 0.0, 0.0, 20.0),
        item(1, ms.DO_CHANGE_SPEED, p=(1.0, 5.0, -1.0, 0.0)),
        item(2, ms.USER_COMMANDS[0], p=(0.25, 0.5, 0.0, 0.0), z=7.0),
        local_wp(3, 100.0, 0.0, 20.0),
        item(4, ms.DO_CHANGE_SPEED, p=(1.0, 10.0, -1.0, 0.0)),
        item(5, ms.USER_COMMANDS[1], p=(1.0, 0.0, 0.0, 0.0)),
        local_wp(6, 100.0, 200.0, 20.0),
    ])
    reached, executed = [], []
    nav = Navigator(v, ModeTable(Flavor.PX4), store, PX4_SITL_HOME, NavParameters(takeoff_alt=20.0),
                    on_reached=reached.append, on_executed=executed.append)
    nav.mission_replaced()
    v.armed = True
    nav.armed_changed()
    nav.switch(Behaviour.MISSION, "test")
    times = {}
    for _ in range(int(80 / v.dt)):
        sp = nav.update()  # items complete at the time the navigator sees them, before the step
        for seq in reached:
            times.setdefault(seq, v.t)
        if nav.mission_state == COMPLETE:
            break
        v.step(sp)
    assert nav.mission_state == COMPLETE and reached == list(range(7))
    assert [c.seq for c in executed] == [1, 2, 4, 5]
    assert executed[1].command == ms.USER_COMMANDS[0] and executed[1].params[:2] == (0.25, 0.5)
    assert executed[1].params[6] == 7.0
    assert executed[0].sim_time == executed[1].sim_time == times[0]  # same step as reaching wp 0
    leg1 = times[3] - times[0]
    leg2 = times[6] - times[3]
    assert leg1 == pytest.approx(100.0 / 5.0, abs=1.0)
    assert leg2 == pytest.approx(200.0 / 10.0, abs=1.5)
    assert math.hypot(v.north - 100.0, v.east - 200.0) < 2.5
