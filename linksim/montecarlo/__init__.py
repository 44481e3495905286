"""Monte-Carlo verifier of a plan's covertness and rate claims (docs/model.md §10).

``check_plan(plan_doc, settings)`` simulates the randomness the planner's bounds abstract away
(true warden and eavesdropper positions in their error disks, the uniform jammer, residual
self-interference, S->W fading, radiometer noise), searches the error disks for the worst case,
and returns a ``covert-relay-check`` 1.0 document with a verdict per check and per plan.
"""

from linksim.montecarlo.check import check_plan
from linksim.montecarlo.check_settings import CheckSettings, make_settings
from linksim.montecarlo.document import check_document_errors
from linksim.montecarlo.jobs import prepare_check

__all__ = ["CheckSettings", "check_document_errors", "check_plan", "make_settings", "prepare_check"]
