"""What the ground station (:mod:`linksim.flight`) and the mock autopilot (:mod:`linksim.mock_autopilot`)
both need to speak MAVLink to each other, and nothing either side does with it.

- :mod:`.dialect` — the one import of :mod:`pymavlink.mavutil`, with MAVLink 2 forced on;
- :mod:`.local_frame` — the local frame's :class:`~.local_frame.Origin`, PX4's local projection (NED <-> lat/lon)
  and the degE7 integer encoding;
- :mod:`.modes` — each flavour's HEARTBEAT custom-mode encodings (PX4, ArduCopter);
- :mod:`.mission_items` — :class:`~.mission_items.MissionItem` and the frame and command sets;
- :mod:`.fence` — fence and rally items (``mission_type`` FENCE / RALLY) and their geometry.

This package imports neither side, nor :mod:`planner`. :mod:`.local_frame` needs no pymavlink; the
other modules import :mod:`.dialect` first, so they are safe to import before anything else.
"""
