"""Flying a plan over MAVLink and verifying the flight.

Layers (data flows one way: plan -> flight -> verification -> document):

- :mod:`.flight_settings` — what a flight is given (:class:`FlightSettings`) and what it tolerates;
- :mod:`.geodesy` — plan metres <-> latitude/longitude (:class:`PlanFrame`);
- :mod:`.mission_builder` — the plan as a timed mission (documented MAV_CMD_USER_1/2 layout)
  and as a setpoint reference; :mod:`.mission_schedule` — such a mission decoded back;
- :mod:`.qgc`, :mod:`.waypoints` — QGroundControl ``.plan`` and ``.waypoints`` files;
- :mod:`.bridge` — the MAVLink 2 ground-station link, one module per service (connection,
  telemetry, mission, action, offboard), speaking :mod:`linksim.mavproto` with the vehicle;
- :mod:`.autopilot_vehicle` — a scenario's vehicle (V_max, H, the planner's power) as our mock takes it;
- :mod:`.procedures`, :mod:`.mission_procedure`, :mod:`.offboard_procedure` —
  upload and verify, then fly as a timed mission or by streamed setpoints;
- :mod:`.estimation` — Kalman filter + RTS smoother over the position telemetry;
- :mod:`.flown_path`, :mod:`.path_checks`, :mod:`.link_checks`, :mod:`.verification` — per-slot
  errors and PASS/FAIL checks with the planner's model;
- :mod:`.recording` — the rerun ``.rrd``;
- :mod:`.session` — :func:`fly_plan`, the whole chain; :mod:`.cli` — ``python -m linksim fly``.

Python API::

    from linksim.flight.flight_settings import FlightSettings
    from linksim.flight.session import fly_plan
    doc = fly_plan(plan_doc, FlightSettings(mode="mission", speedup=50, rrd="flight.rrd"))
    doc["overall"], doc["checks"]
"""
