"""Benchmark of the mock autopilot: mission upload time on loopback and the
achievable speed-up of a 100 s flight.

    python -m benchmarks.mavlink            # writes benchmarks/results/mavlink.{json,md}

1. Upload: a 100-item mission (waypoints) and a 100-slot plan mission (301 items: a waypoint,
   then per slot DO_CHANGE_SPEED, MAV_CMD_USER_1, NAV_WAYPOINT) uploaded over loopback UDP by
   MAVSDK 4.x (MissionRaw) and by a plain pymavlink ground station; median and max of repeats,
   with the vehicle idle (speed-up 1) and while it streams telemetry at speed-up 50. Target:
   <= 1 s for 100 items.
2. Speed-up: the default scenario's Ben2 plan (T = 100 s, 100 slots, climb to H = 75 m first)
   flown as a timed mission by the mock run as its own process (``python -m linksim
   autopilot``) while a ground station consumes every telemetry message, at increasing
   requested speed-ups. Achieved speed-up = simulated / wall time from mission start
   to MISSION_STATE_COMPLETE; "achievable" is the largest requested value reached within 5 %
   with the simulated clock never more than 0.5 s behind. Also the free-running rate of the
   physics + navigator + telemetry loop (sending to one client, no real-time pacing). Target: >= 50.
"""

from __future__ import annotations

import asyncio
import json
import statistics
import sys
import time

from benchmarks.common import RESULTS, machine, machine_sentence, write_result
from linksim.mavproto.dialect import mavlink
from linksim.mock_autopilot.autopilot import MockAutopilot
from linksim.mock_autopilot.launch import launch_autopilot
from linksim.mock_autopilot.settings import AutopilotSettings
from planner import model
from planner.scenario import build_scenario
from planner.plan import solve_plan
from tests.mavlink_fixtures import GroundStation, speed_item, user_item, waypoint

M = mavlink
REPEATS = 5


def waypoint_mission(n: int) -> list:
    return [waypoint(5.0 * k, 0.0, 20.0) for k in range(n)]


def plan_mission():
    """The Ben2 plan of the default scenario as a timed mission (plan x -> east, y -> north)."""
    plan = solve_plan(build_scenario(), "ben2")
    sc, d = plan.scenario, plan.design
    q = d.waypoints - d.waypoints[0]  # fly from the origin
    speeds = model.segment_speeds(d.waypoints, d.alpha, sc.T, sc.N1, sc.N2)
    items = [waypoint(q[0, 1], q[0, 0], sc.H)]
    for n in range(1, sc.N + 1):
        power = d.P_S[n - 1] if n <= sc.N1 else d.P_R[n - sc.N1 - 1]
        items += [speed_item(float(speeds[n - 1])), user_item(1 if n <= sc.N1 else 2, float(power), n),
                  waypoint(q[n, 1], q[n, 0], sc.H)]
    return plan, items


def start(speedup: float, **kw) -> MockAutopilot:
    return MockAutopilot(AutopilotSettings(urls=("udpin:127.0.0.1:0", "udpin:127.0.0.1:0"),
                                           speedup=speedup, **kw)).start()


def upload_pymavlink(items, speedup) -> list:
    times = []
    with start(speedup) as ap:
        gs = GroundStation(ap.links[0].client_url())
        try:
            gs.wait_heartbeat()
            for _ in range(REPEATS):
                t0 = time.perf_counter()
                assert gs.upload(items, timeout=30) == M.MAV_MISSION_ACCEPTED
                times.append(time.perf_counter() - t0)
            assert len(ap.probe.mission_items()) == len(items)
        finally:
            gs.close()
    return times


def upload_mavsdk(items, speedup) -> list:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
    from mavsdk.plugins.mission_raw import MissionItem as RawItem

    raw = [RawItem(i, it["frame"], it["command"], 1 if i == 0 else 0, 1, it.get("param1", 0.0),
                   it.get("param2", 0.0), it.get("param3", 0.0), it.get("param4", 0.0), int(it["x"]),
                   int(it["y"]), float(it["z"]), 0) for i, it in enumerate(items)]
    times = []

    async def session(url):
        m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            await m.add_any_connection(url)
            system = await m.first_autopilot(10.0)
            mission = MissionRawAsync(system)
            for _ in range(REPEATS):
                t0 = time.perf_counter()
                await mission.upload_mission(raw)
                times.append(time.perf_counter() - t0)
        finally:
            m.destroy()

    with start(speedup) as ap:
        asyncio.run(session(ap.links[1].client_url("mavsdk")))
        assert len(ap.probe.mission_items()) == len(items)
    return times


def summary(times) -> dict:
    return {"median_s": round(statistics.median(times), 4), "max_s": round(max(times), 4),
            "runs": len(times)}


def fly(items, speedup: float, timeout: float) -> dict:
    """Fly the mission on the mock run as its own process (as a user runs it) at ``speedup``,
    with a ground station in this process draining all telemetry. Simulated time is read from
    the telemetry's time_boot_ms; the sim-clock lag from the process's final report."""
    with launch_autopilot(["udpin:127.0.0.1:0"], speedup=speedup, extra_args=["--takeoff-alt", "75"]) as proc:
        gs = GroundStation(proc.client_url())
        try:
            gs.wait_heartbeat()
            assert gs.upload(items, timeout=30) == M.MAV_MISSION_ACCEPTED
            assert gs.arm() == 0
            t0 = time.perf_counter()
            assert gs.set_mode("px4", "AUTO_MISSION") == 0
            first = gs.wait("GLOBAL_POSITION_INT", 5)
            gs.wait("MISSION_CURRENT", timeout, lambda m: m.mission_state == 5)
            wall = time.perf_counter() - t0
            last = gs.latest["GLOBAL_POSITION_INT"]
            gs.drain(0.3)
            received = len(gs.track)
        finally:
            gs.close()
    report = proc.stopped or {}
    sim = (last.time_boot_ms - first.time_boot_ms) / 1000.0
    return {"requested": speedup, "sim_s": round(sim, 2), "wall_s": round(wall, 3),
            "achieved": round(sim / wall, 1), "max_sim_lag_s": report.get("max_sim_lag"),
            "loop_load": report.get("loop_load_mean"), "position_messages_received": received,
            "executed_commands": report.get("executed_commands")}


def free_running_rate(items, sim_seconds: float = 140.0) -> dict:
    """Physics + navigator + telemetry encoding and sending to one UDP client, as fast as
    possible (no real-time pacing, no receiving)."""
    import socket

    ap = MockAutopilot(AutopilotSettings(urls=("udpin:127.0.0.1:0",), takeoff_alt=75.0))
    ap.open()
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # a client that never reads
    peer.bind(("127.0.0.1", 0))
    try:
        hello = M.MAVLink(None, srcSystem=255, srcComponent=190)
        peer.sendto(bytes(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(hello)), ("127.0.0.1", ap.links[0].port))
        time.sleep(0.05)
        ap.open_links[0].receive()  # registers the peer, so telemetry is encoded and sent
        assert ap.open_links[0].conn.clients
        from linksim.mavproto.mission_items import MissionItem
        ap.store.replace([MissionItem(i, it["frame"], it["command"], 0, 1, it.get("param1", 0.0),
                                      it.get("param2", 0.0), it.get("param3", 0.0), it.get("param4", 0.0),
                                      it["x"], it["y"], it["z"]) for i, it in enumerate(items)])
        ap.nav.mission_replaced()
        ap.commands.set_armed(True, "benchmark")
        ap.nav.switch(ap.nav.mode.behaviour.MISSION, "benchmark")
        v = ap.vehicle
        t0 = time.perf_counter()
        steps = 0
        while v.t < sim_seconds and ap.nav.mission_state != 5:
            v.step(ap.nav.update())
            steps += 1
            if v.t + 1e-9 >= ap.streams.next_due:
                ap.streams.emit_due(v.t, ap.open_links, ap.telemetry.build)  # encodes and sends to a peerless socket
        v.settle_energy()
        wall = time.perf_counter() - t0
        return {"sim_s": round(v.t, 2), "wall_s": round(wall, 3), "steps": steps,
                "speedup": round(v.t / wall, 1), "complete": ap.nav.mission_state == 5}
    finally:
        ap.close()
        peer.close()


def main() -> int:
    plan, slot_items = plan_mission()
    hundred = waypoint_mission(100)
    out = {"machine": machine(), "upload": {}, "flight": {}}
    for label, items in (("100 waypoints", hundred), (f"100-slot plan ({len(slot_items)} items)", slot_items)):
        for speedup in (1.0, 50.0):
            out["upload"][f"{label}, pymavlink, speed-up {speedup:g}"] = summary(upload_pymavlink(items, speedup))
            out["upload"][f"{label}, MAVSDK, speed-up {speedup:g}"] = summary(upload_mavsdk(items, speedup))
    flights = []
    for speedup in (25.0, 50.0, 100.0, 200.0, 400.0):
        result = fly(slot_items, speedup, timeout=60.0)
        flights.append(result)
        print(json.dumps(result), flush=True)
        if result["achieved"] < 0.95 * speedup:
            break
    achievable = max([f["requested"] for f in flights
                      if f["achieved"] >= 0.95 * f["requested"] and (f["max_sim_lag_s"] or 0.0) <= 0.5],
                     default=0.0)
    out["flight"] = {"plan": {"scheme": "ben2", "T_s": plan.scenario.T, "slots": plan.scenario.N,
                              "items": len(slot_items)},
                     "runs": flights, "achievable_speedup": achievable,
                     "free_running": free_running_rate(slot_items)}
    up100 = max(v["max_s"] for k, v in out["upload"].items() if k.startswith("100 waypoints"))
    out["targets"] = {"upload_100_items_max_s": up100, "upload_target_s": 1.0, "upload_met": up100 <= 1.0,
                      "achievable_speedup": achievable, "speedup_target": 50.0, "speedup_met": achievable >= 50.0}
    write_result(RESULTS, "mavlink", out, render(out), indent=2)
    print(render(out))
    return 0


def render(out: dict) -> str:
    lines = ["# Mock autopilot benchmark", "",
             f"{machine_sentence(out['machine'])}.", "",
             "## Mission upload over loopback UDP", "", "| mission, client, vehicle speed-up | median (s) | max (s) | runs |",
             "|---|---|---|---|"]
    for key, v in out["upload"].items():
        lines.append(f"| {key} | {v['median_s']} | {v['max_s']} | {v['runs']} |")
    f = out["flight"]
    lines += ["", f"## Speed-up of a {f['plan']['T_s']:g} s, {f['plan']['slots']}-slot flight "
              f"({f['plan']['items']} mission items, climb to H first)", "",
              "| requested | achieved | sim (s) | wall (s) | max sim lag (s) | mock loop busy fraction | positions received |",
              "|---|---|---|---|---|---|---|"]
    for r in f["runs"]:
        lines.append(f"| {r['requested']:g} | {r['achieved']} | {r['sim_s']} | {r['wall_s']} | "
                     f"{r['max_sim_lag_s']} | {r['loop_load']} | {r['position_messages_received']} |")
    fr = f["free_running"]
    t = out["targets"]
    lines += ["", f"Free-running loop (physics + navigator + telemetry sent to one client, no pacing): "
              f"{fr['speedup']}x real time ({fr['steps']} steps, {fr['sim_s']} s simulated in {fr['wall_s']} s).",
              "", "## Targets", "",
              f"- upload of 100 items: worst {t['upload_100_items_max_s']} s (target <= 1 s): "
              f"{'met' if t['upload_met'] else 'NOT met'}",
              f"- achievable speed-up: {t['achievable_speedup']:g}x (target >= 50x): "
              f"{'met' if t['speedup_met'] else 'NOT met'}", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
