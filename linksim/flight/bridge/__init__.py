"""The MAVLink bridge: connect to an autopilot, upload and verify a timed mission, fly it (as a
mission or by streamed setpoints), land, and hand back what the vehicle reported.

Everything here speaks plain MAVLink 2 through pymavlink, so it works with PX4 or ArduPilot
SITL as with our mock; what it shares with the mock (dialect, positions, modes, mission items)
comes from :mod:`linksim.mavproto`. One module per service, as MAVSDK's plugins (connection,
telemetry, mission, action, params, offboard); :class:`MavlinkBridge` is all of them on one link.
"""

from linksim.flight.bridge.action import ActionService
from linksim.flight.bridge.mission import MissionService
from linksim.flight.bridge.offboard import OffboardService
from linksim.flight.bridge.params import ParamService
from linksim.flight.bridge.telemetry import TelemetryService


class MavlinkBridge(ActionService, MissionService, OffboardService, ParamService, TelemetryService):
    """A MAVLink 2 ground-station link to one vehicle: the services of this package on one
    :class:`~.connection.Connection` (see the module docstrings)."""

