"""The link simulator: Monte-Carlo verification of a plan (``linksim.montecarlo``) and the
hardware link — a MAVLink mock autopilot (``linksim.mock_autopilot``) and the plan-to-vehicle bridge
with flight verification (``linksim.flight``). Reads plan files; never reaches back into the
planner's solvers."""
