"""covert-relay planner: the paper's robust AO for a UAV-relayed covert and secure link.

Layers, each importing only the ones above it:

- :mod:`planner.scenario` — the validated scenario (inputs);
- :mod:`planner.model` — one vectorized function per physical quantity;
- :mod:`planner.design` — a design's exact evaluation and feasibility;
- :mod:`planner.solvers` — PDSA, powers, trajectory SCA, the AO, schemes, optimal T (typed
  solutions, no plans);
- :mod:`planner.plan` — the versioned plan file, built from a solution (``solve_plan``);
- :mod:`planner.certify`, :mod:`planner.flight_ready` — the certification margin and
  ``certified_solve`` (flight-ready, certify, then solve), the flight-ready recipe;
- :mod:`planner.cli` — the command line.
"""

__version__ = "0.1.0"
