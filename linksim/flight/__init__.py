"""Flying a plan over MAVLink and verifying the flight.

Layers (data flows one way: plan -> flight -> verification -> document):

- :mod:`.geodesy` — plan metres <-> latitude/longitude (:class:`PlanFrame`);
- :mod:`.mission_builder` — the plan as a timed mission (documented MAV_CMD_USER_1/2 layout)
  and as a setpoint reference;
- :mod:`.qgc` — QGroundControl ``.plan`` export and import;
- :mod:`.bridge` — the MAVLink 2 ground-station link, one module per service (connection,
  telemetry, mission, action, offboard), speaking :mod:`linksim.mavproto` with the vehicle;
- :mod:`.mock_vehicle` — a scenario's vehicle (V_max, H, the planner's power) as our mock takes it;
- :mod:`.procedures` — the mission and offboard procedures;
- :mod:`.estimation` — Kalman filter + RTS smoother over the position telemetry;
- :mod:`.verification` — per-slot errors and PASS/FAIL checks with the planner's model;
- :mod:`.recording` — the rerun ``.rrd``;
- :mod:`.session` — :func:`fly_plan`, the whole chain; :mod:`.cli` — ``python -m linksim fly``.

Python API::

    from linksim.flight import fly_plan, FlightSettings, FlightTolerances
    doc = fly_plan(plan_doc, FlightSettings(mode="mission", speedup=50, rrd="flight.rrd"))
    doc["overall"], doc["checks"]
"""

import importlib as _importlib

#: Where each public name lives; loaded on first use (PEP 562), so that importing one module of
#: the package, e.g. its command line, does not load the bridge, the geodesy and the checks.
_HOMES = {
    **dict.fromkeys(("DEFAULT_ORIGIN", "GeodeticOrigin", "PlanFrame"), "linksim.flight.geodesy"),
    **dict.fromkeys(("FlightSettings", "FlightSettingsError"), "linksim.flight.settings"),
    "FlightTolerances": "linksim.flight.verification",
}


def __getattr__(name: str):
    if name in _HOMES:
        value = getattr(_importlib.import_module(_HOMES[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def fly_plan(plan_doc: dict, settings=None) -> dict:
    """Fly a plan document with :class:`FlightSettings` ``settings`` (None: the defaults) and
    return its ``covert-relay-flight`` 1.0 document (see :func:`linksim.flight.session.fly_plan`)."""
    from linksim.flight.session import fly_plan as _fly_plan
    from linksim.flight.settings import FlightSettings

    return _fly_plan(plan_doc, FlightSettings() if settings is None else settings)


__all__ = ["DEFAULT_ORIGIN", "FlightSettings", "FlightSettingsError", "FlightTolerances",
           "GeodeticOrigin", "PlanFrame", "fly_plan"]
