"""How a scheme is solved: the one options object of every solve (scipy-style)."""

from __future__ import annotations

from dataclasses import dataclass

#: The schemes of the paper's §V (docs/model.md §8).
SCHEMES = ("prop", "ben1", "ben2")
#: The power step: the exact closed form or the paper's SCA ``P2.2.2``.
POWER_METHODS = ("closed-form", "sca")


@dataclass(frozen=True)
class SolveOptions:
    """Options of :func:`planner.solvers.schemes.solve`, with the defaults every caller shares.

    - ``power_method``: the power step, the exact closed form or the paper's SCA ``P2.2.2``;
    - ``max_iterations``: the AO's iteration cap per start;
    - ``ben1_alpha``: the fixed α of Ben1 (also one of Prop's held starts);
    - ``joint_power``: the trajectory step moves P_S with the trajectory (False: the paper's
      step with P_S held, ``P2.3.3`` as published);
    - ``workers``: processes running Prop's starts (the plan does not depend on the number).
    """

    power_method: str = "closed-form"
    max_iterations: int = 60
    ben1_alpha: float = 0.5
    joint_power: bool = True
    workers: int = 1
