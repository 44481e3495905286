"""Flying a plan over MAVLink and verifying the flight: plan -> flight -> verification -> document
(the map of its modules is in docs/architecture.md).

Python API::

    from linksim.flight.flight_settings import FlightSettings
    from linksim.flight.session import fly_plan
    doc = fly_plan(plan_doc, FlightSettings(mode="mission", speedup=50, rrd="flight.rrd"))
    doc["overall"], doc["checks"]
"""
