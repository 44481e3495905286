"""The paper's Figs. 2-8 regenerated with Prop, Ben1 and Ben2, and its qualitative claims tested.

``python -m verify paper [-o reports/paper]`` (:func:`reproduce_paper`). Modules:

- :mod:`.sweeps` — the figures' scenario points, their solves, the results keyed by point;
- :mod:`.claims` — the registry of the paper's claims (:data:`~.claims.CLAIMS`), the trend
  tests they use, and the solver's consistency checks;
- :mod:`.figures` — every figure of the paper and the CSV data behind it;
- :mod:`.readme` — the reproduction's ``README.md``;
- :mod:`.reproduce` — the whole chain.
"""

from verify.paper.claims import (CLAIMS, consistency_checks, evaluate_claims, falls, rises, rises_then_falls,
                                 rises_then_levels)
from verify.paper.reproduce import rate_bottleneck, reproduce_paper
from verify.paper.sweeps import CONVERGENCE_T, SCHEMES, SWEEPS, Sweep, paper_points, point_name

__all__ = ["CLAIMS", "CONVERGENCE_T", "SCHEMES", "SWEEPS", "Sweep", "consistency_checks", "evaluate_claims",
           "falls", "paper_points", "point_name", "rate_bottleneck", "reproduce_paper", "rises",
           "rises_then_falls", "rises_then_levels"]
