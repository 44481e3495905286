"""Random smooth feasible starts for the AO, and the best plan the AO reaches from them.

The AO converges to a local optimum that depends on its start; Prop runs it from a fixed
portfolio of starts (:mod:`planner.solvers.portfolio`). This module measures how much that
portfolio leaves on the table: it runs the same AO, with the same settings, from many random
starts and reports the best φ and its distribution.

A random start (:func:`random_start`) is drawn as follows, every number from one
``numpy.random.Generator``:

- **phase 1** flies from q_I over a *bend* point (the chord's midpoint pushed sideways by up to
  40 % of the chord, either side) to a *hub*: a point drawn uniformly on the segment from the
  midpoint of q_S and q̂_W (where the relay hears S and jams W) to q_D, moved by a uniform draw
  in a disk of 30 % of that segment's length;
- **phase 2** flies from the hub to a *loop*: a circle whose radius is drawn log-uniformly
  between the tightest turn at the minimum-power speed (v²/a_max, 5 m without a limit) and
  40 % of |q_D - q_F|, and whose centre is drawn uniformly in a disk of that radius plus 30 m
  around q_D; it enters the circle at the point nearest the hub, goes round it a uniform 0.25
  to n times (n: the turns that half of T at the minimum-power speed would fly, at least 1),
  clockwise or counter-clockwise with equal chance, and leaves it for q_F;
- the polyline is rounded by Chaikin corner cutting, split at the point nearest the hub and
  laid out in N1 and N2 equal steps; α is drawn uniformly in the interval where both phases
  respect V_max (:func:`planner.solvers.initial.feasible_alpha_interval`). A path too long for
  that is pulled toward the straight line q_I -> q_F (the hub's and the bend's offsets, the
  loop's radius and its turns scaled by 0.7, 0.5, 0.3, 0.15) until it fits;
- the closest trajectory that meets V_max and a_max at that α
  (:func:`planner.solvers.flyable.flyable_trajectory`) is flown at the closed-form powers
  (:func:`planner.solvers.portfolio.design_at`); a draw whose design breaks any constraint
  (:func:`planner.design.violations`) is discarded.

Draws go on until K feasible starts are found or ``max_draws`` is spent (then fewer; the study
says how many). The starts depend on the seed only, never on how many workers run them.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from foundation.processes import stop_pool, worker_pool
from planner import model
from planner.design import Design, propulsion_constants, violations
from planner.scenario import Scenario
from planner.solvers import initial
from planner.solvers.ao import AOSettings
from planner.solvers.flyable import flyable_trajectory
from planner.solvers.portfolio import StartJob, advance, design_at

#: Factors by which a path too long for V_max is pulled toward the straight line.
SHRINK = (1.0, 0.7, 0.5, 0.3, 0.15)
#: Points per revolution of the loop's polyline (before Chaikin rounding).
LOOP_POINTS = 48


@dataclass(frozen=True)
class StartShape:
    """The random numbers of one start: hub, bend of phase 1, loop (centre, radius m, signed
    revolutions, + counter-clockwise), all positions in m."""

    hub: tuple[float, float]
    bend: tuple[float, float]
    centre: tuple[float, float]
    radius: float
    turns: float

    def shrunk(self, scenario: Scenario, factor: float) -> "StartShape":
        """The shape pulled toward the straight line q_I -> q_F by ``factor`` (1: unchanged)."""
        q_I, q_F = scenario.point("q_I"), scenario.point("q_F")

        def toward_line(p):
            p = np.asarray(p, dtype=float)
            t = np.clip(np.dot(p - q_I, q_F - q_I) / np.dot(q_F - q_I, q_F - q_I), 0.0, 1.0)
            foot = q_I + t * (q_F - q_I)
            return tuple(foot + factor * (p - foot))

        return StartShape(hub=toward_line(self.hub), bend=toward_line(self.bend), centre=self.centre,
                          radius=self.radius * factor, turns=self.turns * factor)


@dataclass(frozen=True)
class RandomStart:
    """A feasible random start: its draw number (0-based, counting discarded draws), the shape,
    the shrink factor that made it fit and the design."""

    draw: int
    shape: StartShape
    shrink: float
    design: Design

    def describe(self) -> str:
        """One line: where the hub is, how the loop turns, α."""
        s = self.shape
        way = "counter-clockwise" if s.turns > 0 else "clockwise"
        return (f"draw {self.draw}: hub ({s.hub[0]:.0f}, {s.hub[1]:.0f}) m, loop centre "
                f"({s.centre[0]:.0f}, {s.centre[1]:.0f}) m radius {s.radius:.0f} m, "
                f"{abs(s.turns):.2f} turns {way}, shrink {self.shrink:g}, α = {self.design.alpha:.3f}")


@lru_cache(maxsize=8)
def _loiter_speed(scenario: Scenario) -> float:
    """The minimum-power speed (m/s), within V_max: the speed a loop is best flown at."""
    return min(model.minimum_power_speed(scenario.energy_model, **propulsion_constants(scenario)), scenario.V_max)


def draw_shape(scenario: Scenario, rng: np.random.Generator) -> StartShape:
    """The random numbers of one start (see the module docstring)."""
    sc = scenario
    q_I, q_S, q_W = sc.point("q_I"), sc.point("q_S"), sc.point("q_W")
    q_D, q_F = sc.point("q_D"), sc.point("q_F")

    def in_disk(radius):
        r, angle = radius * np.sqrt(rng.uniform()), rng.uniform(0.0, 2 * np.pi)
        return r * np.array([np.cos(angle), np.sin(angle)])

    source_side = 0.5 * (q_S + q_W)
    hub = source_side + rng.uniform() * (q_D - source_side) + in_disk(0.3 * np.linalg.norm(q_D - source_side))
    chord = hub - q_I
    normal = np.array([-chord[1], chord[0]])
    bend = q_I + 0.5 * chord + rng.uniform(-0.4, 0.4) * normal
    v_loiter = _loiter_speed(sc)
    tightest = v_loiter**2 / sc.a_max if sc.a_max is not None else 5.0
    widest = max(0.4 * np.linalg.norm(q_F - q_D), 2 * tightest)
    radius = float(np.exp(rng.uniform(np.log(tightest), np.log(widest))))
    centre = q_D + in_disk(radius + 30.0)
    most_turns = max(0.5 * sc.T * v_loiter / (2 * np.pi * radius), 1.0)
    turns = rng.uniform(0.25, most_turns) * rng.choice((-1.0, 1.0))
    return StartShape(hub=tuple(hub), bend=tuple(bend), centre=tuple(centre), radius=radius,
                      turns=float(turns))


def shape_path(scenario: Scenario, shape: StartShape) -> np.ndarray:
    """Waypoints q[0..N] (m) along the rounded polyline of ``shape``, phase 1 ending nearest the hub."""
    sc = scenario
    hub, centre = np.asarray(shape.hub), np.asarray(shape.centre)
    entry = np.arctan2(*(hub - centre)[::-1])
    steps = max(int(np.ceil(abs(shape.turns) * LOOP_POINTS)), 2)
    angles = entry + 2 * np.pi * shape.turns * np.linspace(0.0, 1.0, steps + 1)
    loop = centre + max(shape.radius, 1e-3) * np.column_stack([np.cos(angles), np.sin(angles)])
    corners = np.vstack([sc.point("q_I"), shape.bend, hub, loop, sc.point("q_F")])
    curve = initial.smooth_polyline(corners, iterations=4)
    k = int(np.argmin(np.linalg.norm(curve - hub, axis=1)))
    k = min(max(k, 1), len(curve) - 2)
    return initial.two_phase_path(sc, curve[:k + 1], curve[k:])


def random_start(scenario: Scenario, rng: np.random.Generator, draw: int = 0) -> RandomStart | None:
    """One random start (see the module docstring), None when the draw yields no feasible design."""
    shape = draw_shape(scenario, rng)
    u = rng.uniform()  # drawn once, so that a retry at a smaller shrink uses the same numbers
    for factor in SHRINK:
        shrunk = shape.shrunk(scenario, factor)
        target = shape_path(scenario, shrunk)
        lo, hi = initial.feasible_alpha_interval(scenario, target)
        lo, hi = max(lo, 0.02), min(hi, 0.98)
        if lo <= hi:
            break
    else:
        return None
    alpha = float(lo + u * (hi - lo))
    waypoints = flyable_trajectory(scenario, target, alpha)
    if waypoints is None:
        return None
    design = design_at(scenario, waypoints, alpha)
    if violations(scenario, design):
        return None
    return RandomStart(draw=draw, shape=shrunk, shrink=factor, design=design)


def draw_budget(k: int, max_draws: int | None = None) -> int:
    """How many draws may be spent on ``k`` feasible starts (default 10 k)."""
    return 10 * k if max_draws is None else max_draws


def random_starts(scenario: Scenario, k: int, seed: int, max_draws: int | None = None) -> list[RandomStart]:
    """Up to ``k`` feasible random starts from ``seed`` within :func:`draw_budget` draws; the
    same list for the same arguments."""
    rng = np.random.default_rng(seed)
    found: list[RandomStart] = []
    for draw in range(draw_budget(k, max_draws)):
        if len(found) == k:
            break
        start = random_start(scenario, rng, draw)
        if start is not None:
            found.append(start)
    return found


@dataclass(frozen=True)
class RandomStartStudy:
    """The AO run to convergence from each random start: ``cse`` per start (bit/s/J, in the
    starts' order), the best start's index, description and converged design, the distribution,
    the AO iterations spent in all, and how many starts were wanted and drawn."""

    wanted: int
    seed: int
    draws: int
    cse: tuple[float, ...]
    best_index: int
    best_start: str
    best_design: Design
    iterations: int

    @property
    def best(self) -> float:
        return self.cse[self.best_index]

    @property
    def quartiles(self) -> tuple[float, float, float]:
        """Lower quartile, median and upper quartile of the starts' φ (bit/s/J)."""
        q1, q2, q3 = np.percentile(self.cse, (25, 50, 75))
        return float(q1), float(q2), float(q3)

    def summary(self) -> dict:
        q1, median, q3 = self.quartiles
        return {"starts": len(self.cse), "wanted": self.wanted, "seed": self.seed, "draws": self.draws,
                "best": self.best, "best_start": self.best_start, "q1": q1, "median": median, "q3": q3,
                "iterations": self.iterations}


def _run(args) -> tuple[float, Design, int]:
    scenario, label, design = args
    result = advance(scenario, StartJob(label, design), AOSettings()).result
    return result.cse, result.design, result.iterations


def run_random_starts(scenario: Scenario, k: int = 40, seed: int = 0, workers: int = 1,
                      max_draws: int | None = None) -> RandomStartStudy:
    """Run Prop's AO (:class:`AOSettings` defaults, as Prop) to convergence from each of
    :func:`random_starts` (``workers`` processes; the result does not depend on the number)."""
    starts = random_starts(scenario, k, seed, max_draws)
    budget = draw_budget(k, max_draws)
    if not starts:
        raise ValueError(f"no feasible random start in {budget} draws")
    tasks = [(scenario, f"random {s.draw}", s.design) for s in starts]
    if workers > 1:
        pool = worker_pool(workers, "fork")
        try:
            runs = list(pool.map(_run, tasks))
        except BaseException:  # an error or Ctrl-C: do not wait for the running starts
            stop_pool(pool)
            raise
        pool.shutdown()
    else:
        runs = [_run(t) for t in tasks]
    cse = tuple(r[0] for r in runs)
    best = max(range(len(runs)), key=lambda i: (cse[i], -i))
    return RandomStartStudy(wanted=k, seed=seed, draws=starts[-1].draw + 1 if len(starts) == k else budget, cse=cse, best_index=best,
                            best_start=starts[best].describe(), best_design=runs[best][1],
                            iterations=sum(r[2] for r in runs))
