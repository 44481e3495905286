"""The paper's Figs. 2-8 regenerated with Prop, Ben1 and Ben2, and its qualitative claims tested.

``python -m verify paper [-o reports/paper]`` (:func:`reproduce_paper`): the figures' points
(:mod:`.sweeps`), the claims (:mod:`.claims`), the figures (:mod:`.figures`), the README
(:mod:`.readme`) and the whole chain (:mod:`.reproduce`).
"""

from verify.paper.claims import evaluate_claims
from verify.paper.reproduce import reproduce_paper

__all__ = ["evaluate_claims", "reproduce_paper"]
