"""What the ground station (:mod:`linksim.flight`) and the mock autopilot (:mod:`linksim.mock_autopilot`)
both need to speak MAVLink to each other, and nothing either side does with it: the dialect,
the local frame and degE7 encoding, the mode encodings, the mission item, fence and rally items,
connection strings and the mock's bounds, one module each.

This package imports neither side, nor :mod:`planner`. :mod:`.local_frame` needs no pymavlink; the
other modules import :mod:`.dialect` first, so they are safe to import before anything else.
"""
