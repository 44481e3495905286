"""The mock autopilot process: links, the scheduler that runs the simulated clock, and message
dispatch to the services (:mod:`.command`, :mod:`.mission`, :mod:`.params`, :mod:`.offboard`).

Clocks. The vehicle, the navigator and the telemetry streams run on *simulated* time, which
advances ``speedup`` times faster than the wall clock in fixed physics steps (``physics_dt``);
every ``time_boot_ms`` / ``time_usec`` the mock sends is simulated time since boot. Things that
judge a real link run on the *wall* clock: HEARTBEAT (1 Hz), the ground-station heartbeat
timeout, the offboard setpoint timeout and the mission-protocol re-requests. The hold before
the link-loss RTL is simulated time (it is a flight decision). The failsafes themselves:
:mod:`.failsafe` (ground link), :mod:`.offboard` (setpoint stream) and :mod:`.geofence`
(fence breaches, checked on the simulated clock; rally points for RTL).

Records for the bridge and tests: :meth:`MockAutopilot.executed_commands` (immediate mission
items with their simulated time), :meth:`MockAutopilot.events`, :meth:`MockAutopilot.snapshot`,
signing counters. Over MAVLink, each executed immediate mission item is announced by
``NAMED_VALUE_INT("MIS_EXEC", seq)`` and each completed item by ``NAMED_VALUE_INT("MIS_REACH",
seq)`` (plus MISSION_ITEM_REACHED), both stamped with the simulated ``time_boot_ms``; and by a
STATUSTEXT ``"MIS_EXEC seq=S cmd=C t=T"``.
"""

from __future__ import annotations

import json
import logging
from collections import deque
import math
import select
import threading
import time
import traceback
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

from linksim.mock_autopilot.command import CommandHandler
from linksim.mock_autopilot.failsafe import FailsafeParameters, GcsLinkFailsafe
from linksim.mock_autopilot.geofence import FenceParameters, FenceService
from linksim.mavproto.dialect import mavlink
from linksim.mavproto.geo import PX4_SITL_HOME, Origin, global_from_ned
from linksim.mock_autopilot.links import PEER_TIMEOUT_S, Link, LinkError, LinkInfo
from linksim.mock_autopilot.mission import MissionItem, MissionProtocol, MissionStore, TransferSettings, home_mission_item
from linksim.mavproto.modes import Flavor, Mode, ModeTable
from linksim.mavproto.limits import MAX_ALTITUDE, MAX_SPEEDUP
from linksim.mock_autopilot.navigator import ExecutedCommand, NavParameters, Navigator
from linksim.mock_autopilot.offboard import SETPOINT_MESSAGES, OffboardInput
from linksim.mock_autopilot.params import ParameterServer
from linksim.mock_autopilot.signing import SignatureVerifier, SigningCounters
from linksim.mock_autopilot.telemetry import StreamSchedule, TelemetryBuilder
from linksim.mock_autopilot.power import DEFAULT_POWER, PowerModel
from linksim.mock_autopilot.vehicle import Battery, Environment, NedState, Vehicle, VehicleLimits

M = mavlink
log = logging.getLogger("linksim.mock_autopilot")

#: Where PX4 SITL sends: the offboard API port (MAVSDK, MAVROS) and the ground-station port.
PX4_SITL_URLS = ("udpout:127.0.0.1:14540", "udpout:127.0.0.1:14550")
AUTOPILOT_COMPONENT = M.MAV_COMP_ID_AUTOPILOT1
MAX_EVENTS_IN_MEMORY = 100_000  # older events stay only in the events file


@dataclass(frozen=True)
class AutopilotSettings:
    """Everything a mock autopilot run is configured with. SI units; times in s.

    ``urls`` require signing when ``signing_key`` is set; ``unsigned_urls`` always accept
    unsigned frames (for clients without signing support). Both empty: :data:`PX4_SITL_URLS`.
    """

    flavor: str = "px4"
    urls: tuple = ()
    unsigned_urls: tuple = ()
    speedup: float = 1.0
    seed: int = 0
    origin: Origin = PX4_SITL_HOME
    signing_key: bytes | None = None
    system_id: int = 1
    limits: VehicleLimits = VehicleLimits()
    environment: Environment = Environment()
    battery: Battery = Battery()
    propulsion: PowerModel = DEFAULT_POWER  # power(airspeed) -> W, passed in (see .power)
    cruise_speed: float = 10.0  # m/s
    takeoff_alt: float = 75.0  # m above home (the scenario's H)
    rtl_alt: float | None = None  # m above home; None: takeoff_alt
    acceptance_radius: float = 2.0  # m
    land_disarm_delay: float = 2.0  # s (sim)
    gcs_timeout: float = 5.0  # s (wall) without a GCS heartbeat before the link-loss failsafe
    failsafe_hold: float = 5.0  # s (sim) of HOLD before the link-loss RTL
    offboard_timeout: float = 1.0  # s (wall) without a setpoint before the offboard failsafe
    peer_timeout: float = PEER_TIMEOUT_S  # s (wall) of silence after which a udpin peer is forgotten
    mission: TransferSettings = TransferSettings()
    physics_dt: float = 0.02  # s (sim)
    events_path: str | None = None  # JSON-lines event log

    def __post_init__(self):
        object.__setattr__(self, "flavor", Flavor(self.flavor).value if self.flavor in ("px4", "ardupilot")
                           else _bad("flavor", self.flavor, "must be 'px4' or 'ardupilot'"))
        object.__setattr__(self, "urls", tuple(self.urls))
        object.__setattr__(self, "unsigned_urls", tuple(self.unsigned_urls))
        for name in ("speedup", "physics_dt", "cruise_speed", "takeoff_alt", "gcs_timeout",
                     "offboard_timeout", "acceptance_radius", "peer_timeout"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                _bad(name, value, "must be a positive number")
        if self.speedup > MAX_SPEEDUP:
            _bad("speedup", self.speedup, f"must be at most {MAX_SPEEDUP:g}")
        for name in ("takeoff_alt", "rtl_alt"):
            if getattr(self, name) is not None and getattr(self, name) > MAX_ALTITUDE:
                _bad(name, getattr(self, name), f"must be at most {MAX_ALTITUDE:g} m")
        for name in ("failsafe_hold", "land_disarm_delay"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                _bad(name, value, "must be a non-negative number")
        if self.rtl_alt is not None and not (math.isfinite(self.rtl_alt) and self.rtl_alt > 0):
            _bad("rtl_alt", self.rtl_alt, "must be a positive number")
        if self.signing_key is not None and len(self.signing_key) != 32:
            _bad("signing_key", f"{len(self.signing_key)} bytes", "must be 32 bytes")
        if not (isinstance(self.system_id, int) and 1 <= self.system_id <= 250):
            _bad("system_id", self.system_id, "must be an integer in 1..250")
        if not isinstance(self.seed, int):
            _bad("seed", self.seed, "must be an integer")

    @property
    def all_urls(self) -> tuple:
        if not self.urls and not self.unsigned_urls:
            return PX4_SITL_URLS
        return self.urls + self.unsigned_urls


def _bad(name, value, why):
    raise ValueError(f"autopilot setting '{name}' {why}, got {value!r}")


@dataclass
class FixedParameters:
    system_id: int
    autostart: int
    speedup: float


@dataclass(frozen=True)
class Event:
    """Something the mock did or saw: simulated and wall time (s since start), kind, detail."""

    sim_time: float
    wall_time: float
    kind: str
    detail: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"sim_time": round(self.sim_time, 6), "wall_time": round(self.wall_time, 6),
                "kind": self.kind, **_json_clean(self.detail)}


@dataclass(frozen=True, kw_only=True)
class VehicleSnapshot(NedState):
    """A consistent copy of the vehicle state (SI units; NED position and ground velocity from
    the origin, as :class:`~linksim.mock_autopilot.vehicle.NedState`)."""

    sim_time: float
    armed: bool
    landed: bool
    mode: str
    custom_mode: int
    behaviour: str
    lat: float
    lon: float
    alt_amsl: float
    energy_j: float
    mission_current: int
    mission_state: int
    mission_count: int
    failsafe: str | None
    sim_lag: float  # s the simulated clock is behind its target (0 when keeping up)


def _severity(kind: str) -> int:
    if kind.startswith("failsafe"):
        return M.MAV_SEVERITY_CRITICAL
    if kind.startswith(("rejected", "handler_error")):
        return M.MAV_SEVERITY_WARNING
    return M.MAV_SEVERITY_INFO


class MockAutopilot:
    """A SITL-style mock autopilot.

    Use in-process (tests, the bridge)::

        with MockAutopilot(AutopilotSettings(urls=("udpin:127.0.0.1:0",), speedup=20)) as ap:
            url = ap.links[0].client_url()      # "udpout:127.0.0.1:PORT" for pymavlink
            ...
            ap.snapshot(), ap.executed_commands(), ap.events(), ap.signing_counters()

    or blocking in the current thread with :meth:`run` (the CLI does that). ``start`` opens
    every link before returning (so ports are known) and raises :class:`LinkError` if one
    cannot be opened.
    """

    def __init__(self, settings: AutopilotSettings | None = None, **overrides):
        if settings is None:
            settings = AutopilotSettings(**overrides)
        elif overrides:
            settings = replace(settings, **overrides)
        self.settings = s = settings
        self.flavor = Flavor(s.flavor)
        self.modes = ModeTable(self.flavor)
        self.origin = s.origin
        self.system, self.component = s.system_id, AUTOPILOT_COMPONENT
        self.uid = int(np.random.default_rng([s.seed, 7]).integers(1, 2**62))
        self.vehicle = Vehicle(s.limits, s.environment, s.propulsion, s.battery, seed=s.seed, dt=s.physics_dt)
        self.store = MissionStore()
        nav_params = NavParameters(cruise_speed=min(s.cruise_speed, s.limits.v_max),
                                   takeoff_alt=s.takeoff_alt,
                                   rtl_alt=s.rtl_alt if s.rtl_alt is not None else s.takeoff_alt,
                                   acceptance_radius=s.acceptance_radius,
                                   land_disarm_delay=s.land_disarm_delay)
        self.nav = Navigator(self.vehicle, self.modes, self.store, self.origin, nav_params,
                             home_seq0=self.flavor is Flavor.ARDUPILOT,
                             on_mode=self._on_mode, on_current=self._on_current,
                             on_reached=self._on_reached, on_executed=self._on_executed,
                             on_event=self.record)
        self.failsafe_params = FailsafeParameters(
            s.gcs_timeout, s.offboard_timeout, s.failsafe_hold,
            2 if self.flavor is Flavor.PX4 else 1)  # PX4 NAV_DLL_ACT 2 = RTL; ArduPilot FS_GCS_ENABLE 1 = RTL
        self.fence_params = FenceParameters.defaults(self.flavor)
        self.params = ParameterServer(self.flavor, {
            "nav": nav_params, "vehicle": self.vehicle, "failsafe": self.failsafe_params,
            "fence": self.fence_params, "fixed": FixedParameters(s.system_id, 10015, s.speedup)},
            on_set=lambda name, value: self.record("param_set", name=name, value=value))
        self.telemetry = TelemetryBuilder(self)
        self.commands = CommandHandler(self)
        self.fences = FenceService(self.flavor, self.origin, self.fence_params, self.vehicle, self.nav,
                                   self.modes, record=self.record, broadcast=self._broadcast,
                                   now_ms=lambda: int(self.vehicle.t * 1000))
        self.nav.rtl_destination = self.fences.rtl_destination
        self.mission = MissionProtocol(
            self.store, system=self.system, component=self.component, settings=s.mission,
            home_item=self._home_item, on_replaced=self.nav.mission_replaced,
            on_set_current=self.nav.set_current, current_message=self.telemetry.mission_current,
            log=self.record, kinds=self.fences.mission_kinds())
        self.verifier = SignatureVerifier(s.signing_key) if s.signing_key is not None else None
        self.links: list[LinkInfo] = []
        self._links: list[Link] = []
        self._streams: dict[int, StreamSchedule] = {}
        self._next_stream_due = 0.0
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._events: deque[Event] = deque(maxlen=MAX_EVENTS_IN_MEMORY)
        self._events_file = None
        self._reject_log_times: dict = {}
        self.error: BaseException | None = None
        # clocks
        self._wall0 = 0.0
        self._next_heartbeat = 0.0
        self.sim_lag = 0.0
        self.max_sim_lag = 0.0
        self.loop_load = 0.0  # busy fraction of the loop over the last second (SYS_STATUS.load)
        self.loop_load_mean = 0.0  # busy fraction since start
        self.gcs_failsafe = GcsLinkFailsafe(self.failsafe_params, self.vehicle, self.nav, self.record)
        self.offboard = OffboardInput(self.flavor, self.vehicle, self.nav, self.origin,
                                      self.failsafe_params, self.record)

    # ================================================================== lifecycle
    def open(self) -> "MockAutopilot":
        """Open every link (binding ports). Called by start/run; safe to call once."""
        if self._links:
            return self
        s = self.settings
        signed_urls = s.urls if (s.urls or s.unsigned_urls) else s.all_urls
        try:
            for url in signed_urls:
                self._add_link(url, allow_unsigned=False)
            for url in s.unsigned_urls:
                self._add_link(url, allow_unsigned=True)
        except LinkError:
            self.close()
            raise
        self.links = [link.info() for link in self._links]
        if s.events_path:
            try:
                path = Path(s.events_path)
                if path.exists() and not path.is_file():  # a FIFO would block, a device fail later
                    self.close()
                    raise ValueError(f"events file '{s.events_path}': not a regular file")
                self._events_file = open(path, "a", encoding="utf-8")
            except OSError as err:
                self.close()
                raise ValueError(f"events file '{s.events_path}': cannot open ({err.strerror})") from None
        self._wall0 = time.monotonic()
        self._next_heartbeat = self._wall0
        self.record("started", flavor=self.flavor.value, speedup=s.speedup, seed=s.seed,
                    links=[info.to_dict() for info in self.links])
        return self

    def _add_link(self, url: str, allow_unsigned: bool) -> None:
        link = Link(url, len(self._links) + 1, system=self.system, component=self.component,
                    key=self.settings.signing_key, allow_unsigned=allow_unsigned, verifier=self.verifier,
                    peer_timeout=self.settings.peer_timeout)
        link.on_reject = self._on_reject
        self._links.append(link)
        self._streams[id(link)] = StreamSchedule()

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
        with self._lock:
            for link in self._links:
                link.close()
            if self._events_file is not None:
                self._events_file.close()
                self._events_file = None

    def __enter__(self) -> "MockAutopilot":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def request_stop(self) -> None:
        """Ask a running loop to end (signal-safe)."""
        self._stop.set()

    def run(self, stop_event: threading.Event | None = None) -> None:
        """Run the loop in this thread until ``stop_event`` (or :meth:`request_stop`)."""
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
            with self._lock:
                self._advance(t0)
                self._wall_tasks(t0)
            busy = time.monotonic() - t0
            fds = [fd for fd in (link.fileno() for link in self._links) if fd is not None]
            timeout = max(0.0, min(0.004, self._next_heartbeat - time.monotonic()))
            try:
                ready = select.select(fds, [], [], timeout)[0] if fds else time.sleep(timeout) or []
            except (OSError, ValueError):
                ready = fds  # a closed fd: let receive() sort it out
            t1 = time.monotonic()
            with self._lock:
                for link in self._links:
                    fd = link.fileno()
                    if fd is None or fd in ready:
                        for msg in link.receive():
                            self._dispatch(msg, link, t1)
                        if link.new_peer:  # greet a new client at once instead of within 1 s
                            link.new_peer = False
                            link.send(self.telemetry.heartbeat())
            busy += time.monotonic() - t1
            busy_time += busy
            busy_total += busy
            if t1 - window_start >= 1.0:
                self.loop_load = min(1.0, busy_time / (t1 - window_start))
                busy_time, window_start = 0.0, t1
            self.loop_load_mean = min(1.0, busy_total / max(1e-9, t1 - run_start))
        self.record("stopped", sim_time=self.vehicle.t, max_sim_lag=self.max_sim_lag,
                    loop_load_mean=self.loop_load_mean)

    def _advance(self, now: float) -> None:
        """Run physics steps up to the simulated time the wall clock asks for (bounded work)."""
        v, dt = self.vehicle, self.vehicle.dt
        target = (now - self._wall0) * self.settings.speedup
        budget_end = now + 0.025
        n = 0
        while v.t + dt <= target + 1e-9:
            v.step(self.nav.update())
            n += 1
            if v.t + 1e-9 >= self._next_stream_due:
                self._emit_streams()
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
            for link in self._links:
                link.refresh_signing_clock()
        self.mission.poll(now)
        self.gcs_failsafe.check_link(now)
        self.offboard.check_timeout(now)

    # ================================================================== outgoing
    def _broadcast(self, msg) -> None:
        for link in self._links:
            link.send(msg)

    def streams_of(self, link: Link) -> StreamSchedule:
        return self._streams[id(link)]

    def streams_changed(self) -> None:
        self._next_stream_due = min((s.next_due() for s in self._streams.values()), default=math.inf)

    def _emit_streams(self) -> None:
        t = self.vehicle.t
        built: dict = {}
        for link in self._links:
            for msg_id in self._streams[id(link)].pop_due(t):
                msg = built.get(msg_id)
                if msg is None:
                    msg = built[msg_id] = self.telemetry.build(msg_id)
                link.send(msg)
        self.streams_changed()

    def statustext(self, severity: int, text: str) -> None:
        self._broadcast(self.telemetry.statustext(severity, text))

    # ================================================================== events
    def record(self, kind: str, **detail) -> None:
        """Record an event (thread: the loop's, or the caller's under the lock)."""
        now = time.monotonic()
        ev = Event(self.vehicle.t, now - self._wall0 if self._wall0 else 0.0, kind, detail)
        with self._lock:
            self._events.append(ev)
            if self._events_file is not None:
                try:
                    self._events_file.write(json.dumps(ev.to_dict(), default=_json_default) + "\n")
                    self._events_file.flush()
                except OSError as err:  # the disk filled up: keep flying, stop logging, say so once
                    log.warning("events file '%s': cannot write (%s); events are no longer logged",
                                self.settings.events_path, err.strerror or err)
                    self._events_file = None
        level = logging.WARNING if _severity(kind) <= M.MAV_SEVERITY_WARNING else logging.INFO
        if kind not in ("command",):
            log.log(level, "t=%.3f %s %s", ev.sim_time, kind, detail)
        if kind.startswith("failsafe") or kind in ("mission_complete", "auto_disarm", "gcs_link_regained",
                                                   "geofence_cleared"):
            self.statustext(_severity(kind), kind.replace("_", " "))

    def _on_reject(self, link: Link, kind: str, msg) -> None:
        key = (link.index, kind)
        now = time.monotonic()
        count = getattr(link.stats.signing, "rejected_" + kind, None)
        if now - self._reject_log_times.get(key, -math.inf) >= 1.0:  # at most one event per second and kind
            self._reject_log_times[key] = now
            self.record("rejected_" + kind, link=link.index, msg=msg.get_type(),
                        src=[msg.get_srcSystem(), msg.get_srcComponent()], total=count)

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

    # ================================================================== state changes
    def set_armed(self, armed: bool, reason: str) -> None:
        v = self.vehicle
        v.armed = armed
        self.nav.armed_changed()
        self.record("armed" if armed else "disarmed", reason=reason)
        if armed:
            self._broadcast(self.telemetry.home_position())
        self._broadcast(self.telemetry.heartbeat())

    def user_mode_change(self, mode: Mode) -> None:
        """A mode change by command: it also ends a pending link-loss escalation."""
        self.gcs_failsafe.mode_commanded()
        self.nav.set_mode(mode, "command")
        self.offboard.mode_commanded(mode.behaviour)

    def setpoint_stream_alive(self) -> bool:
        return self.offboard.stream_alive()

    @property
    def failsafe_active(self) -> str | None:
        """The ground-link failsafe's state (:class:`~linksim.mock_autopilot.failsafe.GcsLinkFailsafe`)."""
        return self.gcs_failsafe.active

    # ================================================================== incoming
    def _dispatch(self, msg, link: Link, now: float) -> None:
        try:
            self._handle(msg, link, now)
        except Exception as err:  # one bad message must never stop the vehicle
            self.record("handler_error", msg=msg.get_type(), error=repr(err),
                        where=traceback.format_exc(limit=3).strip().splitlines()[-1])

    def _handle(self, msg, link: Link, now: float) -> None:
        kind = msg.get_type()
        target = getattr(msg, "target_system", None)
        if target is not None and target not in (0, self.system) and kind != "PING":
            return
        target_comp = getattr(msg, "target_component", None)
        if kind == "HEARTBEAT":
            if msg.type == M.MAV_TYPE_GCS:
                self.gcs_failsafe.gcs_heartbeat(now, link, msg)
            return
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            if target_comp not in (0, self.component):
                return
            self.commands.handle(msg, link)
            return
        if kind.startswith("MISSION_"):
            if target_comp not in (None, 0, self.component):
                return
            self.mission.handle(msg, link, now)
            return
        if kind.startswith("PARAM_"):
            if target_comp not in (None, 0, self.component):
                return
            self.params.handle(msg, link)
            return
        if kind == "PING":
            if msg.target_system == 0 and msg.target_component == 0:
                link.send(M.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                                 msg.get_srcComponent()))
            return
        if kind == "TIMESYNC":
            if msg.tc1 == 0:
                link.send(M.MAVLink_timesync_message(int(self.vehicle.t * 1e9), msg.ts1))
            return
        if kind == "SET_MODE":
            self.commands.handle_set_mode(msg, link)
            return
        if kind in SETPOINT_MESSAGES:
            self.offboard.handle(msg, now)
            return

    # ================================================================== introspection API
    def snapshot(self) -> VehicleSnapshot:
        """A consistent copy of the vehicle state (thread-safe)."""
        with self._lock:
            v, nav = self.vehicle, self.nav
            lat, lon = global_from_ned(v.north, v.east, self.origin)
            return VehicleSnapshot(
                sim_time=v.t, armed=v.armed, landed=v.landed, mode=nav.mode.name,
                custom_mode=nav.mode.custom_mode, behaviour=nav.mode.behaviour.value,
                north=v.north, east=v.east, down=v.down, vn=v.ground_vn, ve=v.ground_ve, vd=v.vd,
                lat=lat, lon=lon, alt_amsl=self.origin.alt - v.down, energy_j=v.energy_j,
                mission_current=nav.current, mission_state=nav.mission_state,
                mission_count=nav.mission_count, failsafe=self.failsafe_active, sim_lag=self.sim_lag)

    def events(self, kind: str | None = None) -> list[Event]:
        """Recorded events (all, or of one kind)."""
        with self._lock:
            return [e for e in self._events if kind is None or e.kind == kind]

    def executed_commands(self) -> list[ExecutedCommand]:
        """Immediate mission items executed so far (DO_CHANGE_SPEED, MAV_CMD_USER_1..5)."""
        with self._lock:
            return list(self.nav.executed)

    def mission_items(self) -> list[MissionItem]:
        with self._lock:
            return list(self.store.items)

    def signing_counters(self, link_index: int | None = None) -> SigningCounters:
        """Signing verdict counts of one link (1-based, as in ``links``) or of all links."""
        with self._lock:
            links = self._links if link_index is None else [self._links[link_index - 1]]
            total = SigningCounters()
            for link in links:
                total = total.add(link.stats.signing)
            return total

    def link_stats(self) -> list[dict]:
        with self._lock:
            return [dict(link.stats.to_dict(), url=link.url) for link in self._links]

    def link_counters(self) -> dict:
        """Totals over all links used by SYS_STATUS."""
        total = {"received": 0, "dropped": 0, "bad_data": 0, "rejected_unsigned": 0,
                 "rejected_bad_signature": 0, "rejected_replayed": 0}
        for link in self._links:
            st, sg = link.stats, link.stats.signing
            total["received"] += st.messages + st.bad_data + st.mavlink1 + sg.rejected
            total["dropped"] += st.bad_data + st.mavlink1 + sg.rejected
            total["bad_data"] += st.bad_data
            total["rejected_unsigned"] += sg.rejected_unsigned
            total["rejected_bad_signature"] += sg.rejected_bad_signature
            total["rejected_replayed"] += sg.rejected_replayed
        return total

    def wait_until(self, predicate: Callable[[VehicleSnapshot], bool], timeout: float,
                   poll: float = 0.01) -> VehicleSnapshot:
        """Wait (wall ``timeout`` s) until ``predicate(snapshot)``; raises TimeoutError."""
        deadline = time.monotonic() + timeout
        while True:
            snap = self.snapshot()
            if predicate(snap):
                return snap
            if self.error is not None:
                raise RuntimeError(f"mock autopilot loop failed: {self.error!r}")
            if time.monotonic() > deadline:
                raise TimeoutError(f"condition not reached within {timeout} s; last state {snap}")
            time.sleep(poll)


def _json_clean(obj):
    """JSON-safe copy: non-finite floats become None (JSON has no NaN)."""
    if isinstance(obj, dict):
        return {k: _json_clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_clean(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def _json_default(obj):
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return str(obj)
