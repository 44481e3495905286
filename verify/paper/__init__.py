"""The paper's Figs. 2-8 regenerated with Prop, Ben1 and Ben2, and its qualitative claims tested.

``python -m verify paper [-o reports/paper]`` (:func:`reproduce_paper`). Modules:

- :mod:`.sweeps` — the figures' scenario points, their solves, the results keyed by point;
- :mod:`.claims` — the registry of the paper's claims (:data:`~.claims.CLAIMS`), the trend
  tests they use, and the solver's consistency checks;
- :mod:`.figures` — every figure of the paper and the CSV data behind it;
- :mod:`.readme` — the reproduction's ``README.md``;
- :mod:`.reproduce` — the whole chain.
"""

from verify.paper.claims import evaluate_claims
from verify.paper.reproduce import reproduce_paper

__all__ = ["evaluate_claims", "reproduce_paper"]
