"""The mock autopilot process: it builds the services, opens the links, and runs the loop that
advances the simulated clock and hands every incoming message to the routing table.

Each service declares the messages it handles (:mod:`.routing`) and gets only what it uses;
:mod:`.telemetry_streams` builds the outgoing messages and schedules the streams.

Clocks. The vehicle, the navigator and the telemetry streams run on *simulated* time, which
advances ``speedup`` times faster than the wall clock in fixed physics steps (``physics_dt``);
every ``time_boot_ms`` / ``time_usec`` the mock sends is simulated time since boot. Things that
judge a real link run on the *wall* clock: HEARTBEAT (1 Hz), the ground-station heartbeat
timeout, the offboard setpoint timeout and the mission-protocol re-requests. The hold before
the link-loss RTL is simulated time (it is a flight decision). The failsafes themselves:
:mod:`.failsafe` (ground link), :mod:`.offboard_setpoints` (setpoint stream) and
:mod:`.geofence` (fence breaches, checked on the simulated clock; rally points for RTL).

Over MAVLink, each executed immediate mission item is announced by ``NAMED_VALUE_INT("MIS_EXEC",
seq)`` and each completed item by ``NAMED_VALUE_INT("MIS_REACH", seq)`` (plus
MISSION_ITEM_REACHED), both stamped with the simulated ``time_boot_ms``; and by a STATUSTEXT
``"MIS_EXEC seq=S cmd=C t=T"``.
"""

from __future__ import annotations

import logging
import math
import select
import threading
import time
from dataclasses import dataclass

import numpy as np

from foundation.io import FileError
from linksim.mavproto.dialect import mavlink as M
from linksim.mavproto.local_frame import global_from_ned
from linksim.mavproto.mission_items import MissionItem
from linksim.mavproto.modes import Flavor, Mode, ModeTable
from linksim.mock_autopilot.command_server import CommandHandler
from linksim.mock_autopilot.event_log import EventLog
from linksim.mock_autopilot.failsafe import FailsafeParameters, GcsLinkFailsafe
from linksim.mock_autopilot.geofence import FenceParameters, FenceService
from linksim.mock_autopilot.links import Link, LinkError, LinkInfo, link_totals
from linksim.mock_autopilot.mission_server import MissionProtocol, MissionStore, home_mission_item
from linksim.mock_autopilot.navigator import ExecutedCommand, NavParameters, Navigator
from linksim.mock_autopilot.offboard_setpoints import OffboardInput
from linksim.mock_autopilot.parameter_server import ParameterServer
from linksim.mock_autopilot.probe import AutopilotProbe
from linksim.mock_autopilot.routing import MessageRouter, Route
from linksim.mock_autopilot.settings import AutopilotSettings
from linksim.mock_autopilot.signing import SignatureVerifier, Verdict
from linksim.mock_autopilot.telemetry_streams import StreamTable, TelemetryBuilder
from linksim.mock_autopilot.vehicle import Vehicle

log = logging.getLogger("linksim.mock_autopilot")

AUTOPILOT_COMPONENT = M.MAV_COMP_ID_AUTOPILOT1


@dataclass
class FixedParameters:
    """Read-only parameters: the system id, PX4's airframe (SYS_AUTOSTART) and the speedup."""

    system_id: int
    autostart: int
    speedup: float


class MockAutopilot:
    """A SITL-style mock autopilot.

    Use in-process (tests)::

        settings = AutopilotSettings(flavor="px4", urls=("udpin:127.0.0.1:0",), speedup=20, seed=1,
                                     limits=VehicleLimits(v_max=sc.V_max), takeoff_alt=sc.H,
                                     propulsion=Propulsion.from_scenario(sc))  # linksim.flight.autopilot_vehicle
        with MockAutopilot(settings) as ap:
            url = ap.links[0].client_url()          # "udpout:127.0.0.1:PORT" (pymavlink)
            url = ap.links[0].client_url("mavsdk")  # "udpout://127.0.0.1:PORT" (MAVSDK)
            ...
            ap.probe.snapshot(), ap.probe.executed_commands(), ap.probe.events("mode")
            ap.probe.wait_until(lambda s: s.landed and not s.armed, timeout=10)

    or blocking in the current thread with :meth:`run` (the CLI does that). ``start`` opens
    every link before returning (so ports are known) and raises :class:`LinkError` if one
    cannot be opened.
    """

    def __init__(self, settings: AutopilotSettings = AutopilotSettings()):
        self.settings = s = settings
        self.flavor = Flavor(s.flavor)
        self.modes = ModeTable(self.flavor)
        self.origin = s.origin
        self.system, self.component = s.system_id, AUTOPILOT_COMPONENT
        self.uid = int(np.random.default_rng([s.seed, 7]).integers(1, 2**62))
        self.lock = threading.RLock()
        self.links: list[LinkInfo] = []  # where each link is (ports known once open)
        self.open_links: list[Link] = []
        self.streams = StreamTable()
        self.vehicle = Vehicle(s.limits, s.environment, s.propulsion, s.battery, seed=s.seed, dt=s.physics_dt)
        self.event_log = EventLog(lambda: self.vehicle.t, self._statustext)
        self.record = self.event_log.record
        self._build_flight_services(s)
        self._build_protocol_services(s)
        self.router = MessageRouter(self.system, self.component, self.record)
        for routes in (self.gcs_failsafe.routes(), self.commands.routes(), self.mission.routes(),
                       self.params.routes(), self.offboard.routes(), self._link_time_routes()):
            self.router.add(routes)
        self.verifier = SignatureVerifier(s.signing_key) if s.signing_key is not None else None
        self.probe = AutopilotProbe(self)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._reject_log_times: dict = {}
        self.error: BaseException | None = None
        self._wall0 = 0.0
        self._next_heartbeat = 0.0
        self.sim_lag = 0.0
        self.max_sim_lag = 0.0
        self.loop_load = 0.0  # busy fraction of the loop over the last second (SYS_STATUS.load)
        self.loop_load_mean = 0.0  # busy fraction since start

    def _build_flight_services(self, s: AutopilotSettings) -> None:
        """The navigator, the geofence and the failsafes."""
        self.store = MissionStore()
        self.nav_params = NavParameters(cruise_speed=min(s.cruise_speed, s.limits.v_max),
                                        takeoff_alt=s.takeoff_alt,
                                        rtl_alt=s.rtl_alt if s.rtl_alt is not None else s.takeoff_alt,
                                        acceptance_radius=s.acceptance_radius,
                                        land_disarm_delay=s.land_disarm_delay)
        self.nav = Navigator(self.vehicle, self.modes, self.store, self.origin, self.nav_params,
                             home_seq0=self.flavor is Flavor.ARDUPILOT,
                             on_mode=self._on_mode, on_current=self._on_current,
                             on_reached=self._on_reached, on_executed=self._on_executed,
                             on_event=self.record)
        self.failsafe_params = FailsafeParameters(
            s.gcs_timeout, s.offboard_timeout, s.failsafe_hold,
            2 if self.flavor is Flavor.PX4 else 1)  # PX4 NAV_DLL_ACT 2 = RTL; ArduPilot FS_GCS_ENABLE 1 = RTL
        self.fence_params = FenceParameters.defaults(self.flavor)
        self.fences = FenceService(self.flavor, self.origin, self.fence_params, self.vehicle, self.nav,
                                   self.modes, record=self.record, broadcast=self._broadcast,
                                   now_ms=lambda: int(self.vehicle.t * 1000))
        self.nav.rtl_destination = self.fences.rtl_destination
        self.gcs_failsafe = GcsLinkFailsafe(self.failsafe_params, self.vehicle, self.nav, self.record)
        self.offboard = OffboardInput(self.flavor, self.vehicle, self.nav, self.origin,
                                      self.failsafe_params, self.record)

    def _build_protocol_services(self, s: AutopilotSettings) -> None:
        """Parameters, telemetry, commands and the mission protocol."""
        self.params = ParameterServer(self.flavor, {
            "nav": self.nav_params, "vehicle": self.vehicle, "failsafe": self.failsafe_params,
            "fence": self.fence_params, "fixed": FixedParameters(s.system_id, 10015, s.speedup)},
            on_set=lambda name, value: self.record("param_set", name=name, value=value))
        self.telemetry = TelemetryBuilder(
            self.vehicle, self.nav, self.modes, self.origin, self.fences, self.gcs_failsafe,
            link_counters=lambda: link_totals(self.open_links), loop_load=lambda: self.loop_load,
            uid=self.uid)
        self.commands = CommandHandler(
            self.vehicle, self.nav, self.modes, self.origin, self.telemetry, self.streams,
            self.gcs_failsafe, self.offboard, record=self.record, broadcast=self._broadcast,
            default_cruise_speed=s.cruise_speed)
        self.mission = MissionProtocol(
            self.store, settings=s.mission,
            home_item=self._home_item, on_replaced=self.nav.mission_replaced,
            on_set_current=self.nav.set_current, current_message=self.telemetry.mission_current,
            log=self.record, kinds=self.fences.mission_kinds())

    # ================================================================== lifecycle
    def open(self) -> "MockAutopilot":
        """Open every link (binding ports). Called by start/run; safe to call once."""
        if self.open_links:
            return self
        s = self.settings
        signed_urls = s.urls if (s.urls or s.unsigned_urls) else s.all_urls
        try:
            for url in signed_urls:
                self._add_link(url, allow_unsigned=False)
            for url in s.unsigned_urls:
                self._add_link(url, allow_unsigned=True)
            self.links = [link.info() for link in self.open_links]
            if s.events_path:
                self.event_log.open_file(s.events_path)
        except (LinkError, FileError):
            self.close()
            raise
        self._wall0 = time.monotonic()
        self._next_heartbeat = self._wall0
        self.event_log.start_clock(self._wall0)
        self.record("started", flavor=self.flavor.value, speedup=s.speedup, seed=s.seed,
                    links=[info.to_dict() for info in self.links])
        return self

    def _add_link(self, url: str, allow_unsigned: bool) -> None:
        link = Link(url, len(self.open_links) + 1, system=self.system, component=self.component,
                    key=self.settings.signing_key, allow_unsigned=allow_unsigned, verifier=self.verifier,
                    peer_timeout=self.settings.peer_timeout)
        link.on_reject = self._on_reject
        self.open_links.append(link)
        self.streams.add(link)

    def start(self) -> "MockAutopilot":
        """Open the links and run the loop in a daemon thread; returns once the ports are bound."""
        self.open()
        self._thread = threading.Thread(target=self._run_guarded, name="mock-autopilot", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the loop thread (bounded wait) and close the links."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        self.close()

    def close(self) -> None:
        with self.lock:
            for link in self.open_links:
                link.close()
            self.event_log.close()

    def __enter__(self) -> "MockAutopilot":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def run(self, stop_event: threading.Event | None = None) -> None:
        """Run the loop in this thread until ``stop_event`` is set."""
        self.open()
        if stop_event is not None:
            self._stop = stop_event
        self._loop()

    def _run_guarded(self) -> None:
        try:
            self._loop()
        except BaseException as err:  # surfaced to tests through .error
            self.error = err
            log.exception("mock autopilot loop failed")

    # ================================================================== the loop
    def _loop(self) -> None:
        busy_time, window_start = 0.0, time.monotonic()
        run_start, busy_total = window_start, 0.0
        while not self._stop.is_set():
            t0 = time.monotonic()
            with self.lock:
                self._advance(t0)
                self._wall_tasks(t0)
            busy = time.monotonic() - t0
            ready = self._wait_for_input()
            t1 = time.monotonic()
            with self.lock:
                self._receive(ready, t1)
            busy += time.monotonic() - t1
            busy_time += busy
            busy_total += busy
            if t1 - window_start >= 1.0:
                self.loop_load = min(1.0, busy_time / (t1 - window_start))
                busy_time, window_start = 0.0, t1
            self.loop_load_mean = min(1.0, busy_total / max(1e-9, t1 - run_start))
        self.record("stopped", sim_time=self.vehicle.t, max_sim_lag=self.max_sim_lag,
                    loop_load_mean=self.loop_load_mean)

    def _wait_for_input(self) -> list:
        """The links' descriptors ready to read, waiting at most 4 ms (or until the heartbeat)."""
        fds = [fd for fd in (link.fileno() for link in self.open_links) if fd is not None]
        timeout = max(0.0, min(0.004, self._next_heartbeat - time.monotonic()))
        try:
            return select.select(fds, [], [], timeout)[0] if fds else time.sleep(timeout) or []
        except (OSError, ValueError):
            return fds  # a closed fd: let receive() sort it out

    def _receive(self, ready: list, now: float) -> None:
        for link in self.open_links:
            fd = link.fileno()
            if fd is None or fd in ready:
                for msg in link.receive():
                    self.router.dispatch(msg, link, now)
                if link.new_peer:  # greet a new client at once instead of within 1 s
                    link.new_peer = False
                    link.send(self.telemetry.heartbeat())

    def _advance(self, now: float) -> None:
        """Run physics steps up to the simulated time the wall clock asks for (bounded work)."""
        v, dt = self.vehicle, self.vehicle.dt
        target = (now - self._wall0) * self.settings.speedup
        budget_end = now + 0.025
        n = 0
        while v.t + dt <= target + 1e-9:
            v.step(self.nav.update())
            n += 1
            if v.t + 1e-9 >= self.streams.next_due:
                self.streams.emit_due(v.t, self.open_links, self.telemetry.build)
            self.gcs_failsafe.check_escalation()
            self.fences.check()
            if n % 128 == 0 and time.monotonic() > budget_end:
                break
        v.settle_energy()
        self.sim_lag = max(0.0, target - v.t)
        self.max_sim_lag = max(self.max_sim_lag, self.sim_lag)

    def _wall_tasks(self, now: float) -> None:
        if now >= self._next_heartbeat:
            self._broadcast(self.telemetry.heartbeat())
            self._next_heartbeat += 1.0
            if self._next_heartbeat < now:
                self._next_heartbeat = now + 1.0
            for link in self.open_links:
                link.refresh_signing_clock()
        self.mission.poll(now)
        self.gcs_failsafe.check_link(now)
        self.offboard.check_timeout(now)

    # ================================================================== outgoing
    def _broadcast(self, msg) -> None:
        for link in self.open_links:
            link.send(msg)

    def _statustext(self, severity: int, text: str) -> None:
        self._broadcast(self.telemetry.statustext(severity, text))

    def _on_reject(self, link: Link, verdict: Verdict, total: int, msg) -> None:
        key = (link.index, verdict)
        now = time.monotonic()
        if now - self._reject_log_times.get(key, -math.inf) >= 1.0:  # at most one event per second and kind
            self._reject_log_times[key] = now
            self.record("rejected_" + verdict.value, link=link.index, msg=msg.get_type(),
                        src=[msg.get_srcSystem(), msg.get_srcComponent()], total=total)

    # ================================================================== navigator callbacks
    def _on_mode(self, mode: Mode, reason: str) -> None:
        self.record("mode", mode=mode.name, reason=reason)
        self._broadcast(self.telemetry.heartbeat())

    def _on_current(self, seq: int) -> None:
        self._broadcast(self.telemetry.mission_current())

    def _on_reached(self, seq: int) -> None:
        self._broadcast(self.telemetry.mission_item_reached(seq))
        self._broadcast(self.telemetry.named_value_int("MIS_REACH", seq))

    def _on_executed(self, cmd: ExecutedCommand) -> None:
        self._broadcast(self.telemetry.named_value_int("MIS_EXEC", cmd.seq))
        self._broadcast(self.telemetry.statustext(
            M.MAV_SEVERITY_INFO, f"MIS_EXEC seq={cmd.seq} cmd={cmd.command} t={cmd.sim_time:.3f}"))
        self.record("mission_command_executed", **cmd.to_dict())

    def _home_item(self) -> MissionItem | None:
        if self.flavor is not Flavor.ARDUPILOT:
            return None
        hn, he, _ = self.nav.home
        lat, lon = global_from_ned(hn, he, self.origin)
        return home_mission_item(self.origin, lat, lon)

    # ================================================================== link-level time
    def _link_time_routes(self) -> dict[int, Route]:
        """PING (answered only when broadcast, whatever its target) and TIMESYNC requests."""
        return {M.MAVLINK_MSG_ID_PING: Route(self._on_ping, to_component=False, to_system=False),
                M.MAVLINK_MSG_ID_TIMESYNC: Route(self._on_timesync, to_component=False)}

    def _on_ping(self, msg, link: Link, now: float) -> None:
        if msg.target_system == 0 and msg.target_component == 0:
            link.send(M.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                             msg.get_srcComponent()))

    def _on_timesync(self, msg, link: Link, now: float) -> None:
        if msg.tc1 == 0:
            link.send(M.MAVLink_timesync_message(int(self.vehicle.t * 1e9), msg.ts1))
