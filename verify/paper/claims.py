"""The paper's qualitative claims, each a registered test of the solved data, and the solver's
consistency checks.

Each claim test is a small function of the solved results that says *reproduced* or *not
reproduced* and gives the numbers it looked at; tolerances are stated in the claim's
``criterion``. A claim the model cannot express (Fig. 6's "two observation frequencies of W",
docs/model.md §8.7) is listed as *not reproducible as stated*. :data:`CLAIMS` is the registry,
in the order the claims are reported.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from verify.plan_figures import SCHEME_LABELS
from verify.paper.sweeps import CONVERGENCE_T, SCHEMES, SWEEPS, Results, Sweep

#: Relative tolerance below which a change in φ counts as flat (solver accuracy, local optima).
FLAT_RTOL = 1e-3
#: Relative change that counts as a real rise or fall.
TREND_RTOL = 1e-2


# ------------------------------------------------------------------------------ trend tests

def _rel(a: float, b: float) -> float:
    return (a - b) / max(abs(b), 1e-300)


def largest_drop(y: Sequence[float]) -> tuple[float, int]:
    """Largest relative decrease between neighbours, and where (index of the lower point)."""
    worst, where = 0.0, -1
    for i in range(1, len(y)):
        drop = -_rel(y[i], y[i - 1])
        if drop > worst:
            worst, where = drop, i
    return worst, where


def rises(y: Sequence[float], sign: int = 1, against: str = "drop") -> tuple[bool, str]:
    """φ rises overall (last >= first by TREND_RTOL) and never drops by more than FLAT_RTOL
    (``sign`` -1: falls, and never rises by more than FLAT_RTOL)."""
    gain = _rel(y[-1], y[0])
    back, at = largest_drop([sign * v for v in y])
    ok = sign * gain >= TREND_RTOL and back <= FLAT_RTOL
    text = f"overall change {gain:+.2%}, largest {against} between neighbours {back:.2%}"
    return ok, text + (f" (at point {at + 1})" if back > FLAT_RTOL else "")


def falls(y: Sequence[float]) -> tuple[bool, str]:
    """φ falls overall (last <= first by TREND_RTOL) and never rises by more than FLAT_RTOL."""
    return rises(y, -1, "rise")


def rises_then_levels(x: Sequence[float], y: Sequence[float]) -> tuple[bool, str]:
    """Rising (as :func:`rises`), and the rise over the upper half of the sweep smaller than over the lower half."""
    ok, text = rises(y)
    mid = len(y) // 2
    lower, upper = _rel(y[mid], y[0]), _rel(y[-1], y[mid])
    levels = upper < lower
    return ok and levels, (f"{text}; rise over x <= {x[mid]:g}: {lower:+.2%}, over x >= {x[mid]:g}: {upper:+.2%}")


def rises_then_falls(x: Sequence[float], y: Sequence[float]) -> tuple[bool, str]:
    """The maximum is interior, with a rise of TREND_RTOL before it and a fall of TREND_RTOL after it."""
    k = int(np.argmax(y))
    rise, fall = _rel(y[k], y[0]), _rel(y[k], y[-1])
    ok = 0 < k < len(y) - 1 and rise >= TREND_RTOL and fall >= TREND_RTOL
    return ok, (f"maximum φ = {y[k]:.4g} at {x[k]:g}; rise from the first point {rise:+.2%}, "
                f"above the last point by {fall:+.2%}")


# ------------------------------------------------------------------------------ the registry

@dataclass(frozen=True)
class ClaimData:
    """What every claim test reads: the solved results and the figures' points."""

    results: Results
    sweeps: dict[str, Sweep]  # by figure
    convergence_T: tuple[float, ...]
    max_iterations: int


ClaimTest = Callable[[ClaimData], list[dict]]
#: The claim tests, in the order they are reported.
CLAIMS: list[ClaimTest] = []


def registered(test: ClaimTest) -> ClaimTest:
    """Add a claim test to :data:`CLAIMS`."""
    CLAIMS.append(test)
    return test


def claim_entry(cid: str, figure: str, claim: str, criterion: str, ok: bool | None, numbers: str) -> dict:
    """One row of the claims table."""
    status = "not evaluated" if ok is None else ("reproduced" if ok else "not reproduced")
    return {"id": cid, "figure": figure, "claim": claim, "criterion": criterion, "status": status,
            "numbers": numbers}


def evaluate_claims(results: dict, base: dict, sweeps: Sequence[Sweep] = SWEEPS,
                    convergence_T: Sequence[float] = CONVERGENCE_T, max_iterations: int = 10) -> list[dict]:
    """The paper's qualitative claims tested on solved results keyed by (point name, scheme)."""
    data = ClaimData(Results(results, base), {s.figure: s for s in sweeps}, tuple(convergence_T),
                     max_iterations)
    return [entry for test in CLAIMS for entry in test(data)]


def _per_scheme(data: ClaimData, cid: str, figure: str, claim: str, criterion: str,
                test: Callable[[list, list], tuple[bool, str]]) -> list[dict]:
    """One claim per scheme about φ along the sweep of ``figure`` (none if it is not swept)."""
    sweep = data.sweeps.get(figure)
    if sweep is None:
        return []
    out = []
    for scheme in SCHEMES:
        xs, ys, missing = data.results.series(sweep, scheme)
        name = f"{claim} ({SCHEME_LABELS[scheme]})"
        if len(ys) < 3:
            out.append(claim_entry(f"{cid}-{scheme}", figure, name, criterion, None, f"only {len(ys)} points solved"))
            continue
        ok, text = test(xs, ys)
        values = ", ".join(f"{x:g}: {y:.4g}" for x, y in zip(xs, ys))
        miss = f"; failed points: {', '.join(missing)}" if missing else ""
        out.append(claim_entry(f"{cid}-{scheme}", figure, name, criterion, ok,
                               f"{text}. φ (bit/s/J) by {sweep.key}: {values}{miss}"))
    return out


# ------------------------------------------------------------------------------ the claims

def _convergence_counts(data: ClaimData) -> tuple[dict, dict]:
    """Per (T, scheme): AO iterations to the stopping rule, and to within 1% of the final φ."""
    iters, near = {}, {}
    for T in data.convergence_T:
        for scheme in SCHEMES:
            rec = data.results.done({"T": T}, scheme)
            if rec is None:
                continue
            trace = [row["cse"] for row in rec["plan"]["trace"]]
            iters[(T, scheme)] = len(trace) - 1
            final = trace[-1]
            near[(T, scheme)] = next(i for i, v in enumerate(trace) if v >= final - 0.01 * abs(final))
    return iters, near


def _listing(counts: dict) -> str:
    return ", ".join(f"{SCHEME_LABELS[s]} T={T:g}: {n}" for (T, s), n in sorted(counts.items()))


@registered
def convergence(data: ClaimData) -> list[dict]:
    """Fig. 2: Algorithm 2 stops, and φ plateaus, within about 10 iterations."""
    iters, near = _convergence_counts(data)
    if not iters:
        return [claim_entry("convergence-stop", "fig02", "Algorithm 2 converges within about 10 iterations",
                            "", None, "no convergence run finished")]
    limit = data.max_iterations
    Ts = ", ".join(f"{t:g}" for t in data.convergence_T)
    worst = max(iters, key=iters.get)
    stop = claim_entry(
        "convergence-stop", "fig02", "Algorithm 2 converges within about 10 iterations",
        f"the AO stopping rule (gain in φ <= ξ̂ = {data.results.base.get('xi', 0.01):g}) is met within {limit} "
        f"iterations for every T in {{{Ts}}} and scheme",
        max(iters.values()) <= limit,
        f"iterations to the stopping rule: {_listing(iters)}; most: {iters[worst]} ({SCHEME_LABELS[worst[1]]}, "
        f"T = {worst[0]:g} s)")
    worst = max(near, key=near.get)
    plateau = claim_entry(
        "convergence-1pct", "fig02", "φ plateaus within about 10 iterations",
        f"φ is within 1% of its final value within {limit} iterations for every T and scheme",
        max(near.values()) <= limit,
        f"iterations to within 1%: most {near[worst]} ({SCHEME_LABELS[worst[1]]}, T = {worst[0]:g} s); "
        + _listing(near))
    return [stop, plateau]


@registered
def prop_best(data: ClaimData) -> list[dict]:
    """Prop is above Ben1 and Ben2 at every solved point."""
    gaps = []
    for name in sorted({name for name, _ in data.results.records}):
        recs = {s: data.results.records.get((name, s)) for s in SCHEMES}
        if all(r is not None and r["status"] == "done" for r in recs.values()):
            phi = {s: r["metrics"]["cse"] for s, r in recs.items()}
            gaps.append((_rel(phi["prop"], max(phi["ben1"], phi["ben2"])), name or "default", phi))
    if not gaps:
        return []
    g, where, phi = min(gaps)
    return [claim_entry(
        "prop-best", "fig02, fig05-fig08", "Prop is above Ben1 and Ben2 at every point",
        "φ_Prop > max(φ_Ben1, φ_Ben2) at every solved point of Figs. 2-8",
        all(gap > 0 for gap, _, _ in gaps),
        f"{sum(gap > 0 for gap, _, _ in gaps)} of {len(gaps)} points; smallest margin {g:+.2%} at "
        f"{where} (Prop {phi['prop']:.4g}, Ben1 {phi['ben1']:.4g}, Ben2 {phi['ben2']:.4g} bit/s/J)")]


@registered
def eps_rise_level(data: ClaimData) -> list[dict]:
    """Fig. 5: φ rises with ε, then levels off."""
    return _per_scheme(data, "eps-rise-level", "fig05", "φ rises with ε, then levels off",
                       f"rises: last point >= first by {TREND_RTOL:.0%} and no drop > {FLAT_RTOL:.1%} between "
                       f"neighbours; levels: the rise over the upper half of the ε range is smaller than over "
                       f"the lower half", rises_then_levels)


@registered
def T_rise_fall(data: ClaimData) -> list[dict]:
    """Fig. 6: φ rises, then falls with T."""
    return _per_scheme(data, "T-rise-fall", "fig06", "φ rises, then falls with T",
                       f"the maximum over T is interior, >= {TREND_RTOL:.0%} above the first and the last point",
                       rises_then_falls)


@registered
def alpha_falls_T(data: ClaimData) -> list[dict]:
    """Fig. 3: Prop's optimal α falls as T grows."""
    alphas = [(T, rec["metrics"]["alpha"]) for T in data.convergence_T
              if (rec := data.results.done({"T": T}, "prop")) is not None]
    if len(alphas) < 2:
        return []
    ys = [a for _, a in alphas]
    extra = ""
    sweep = data.sweeps.get("fig06")
    if sweep is not None:
        xs, grid, _ = data.results.series(sweep, "prop", lambda rec: rec["metrics"]["alpha"])
        extra = f"; on the Fig. 6 grid: {', '.join(f'{T:g}: {a:.4f}' for T, a in zip(xs, grid))}"
    return [claim_entry(
        "alpha-falls-T", "fig03", "The optimal α falls as T grows (Prop)",
        f"α strictly decreasing over T in {{{', '.join(f'{t:g}' for t in data.convergence_T)}}} s",
        all(b < a for a, b in zip(ys, ys[1:])),
        "α by T: " + ", ".join(f"{T:g}: {a:.4f}" for T, a in alphas) + extra)]


@registered
def PJ_rise(data: ClaimData) -> list[dict]:
    """Fig. 7: φ rises with P̂."""
    return _per_scheme(data, "PJ-rise", "fig07", "φ rises with P̂",
                       f"last point >= first by {TREND_RTOL:.0%} and no drop > {FLAT_RTOL:.1%} between neighbours",
                       lambda x, y: rises(y))


@registered
def r_fall(data: ClaimData) -> list[dict]:
    """Fig. 8: φ falls with r_j."""
    return _per_scheme(data, "r-fall", "fig08", "φ falls with r_j",
                       f"last point <= first by {TREND_RTOL:.0%} and no rise > {FLAT_RTOL:.1%} between neighbours",
                       lambda x, y: falls(y))


@registered
def observation_frequencies(data: ClaimData) -> list[dict]:
    """Fig. 6's two observation frequencies of W: not in the model (docs/model.md §8.7)."""
    entry = claim_entry(
        "fig06-observation-frequencies", "fig06", "Fig. 6 compares two observation frequencies of W",
        "the model must define the warden's observation frequency",
        None, "The paper's model has no observation frequency (the warden's radiometer is analysed with "
              "infinitely many samples per slot); docs/model.md §8.7: not reproducible as stated. Fig. 6 here "
              "shows φ against T for the three schemes only.")
    entry["status"] = "not reproducible as stated"
    return [entry]


# ------------------------------------------------------------------------------ consistency

#: Sweeps along which every scheme's feasible set only grows (ε: the covert cap rises) or only
#: shrinks (r_j: the robust gains get worse), so its optimal φ must be monotone.
RELAXATIONS = {"eps": ("non-decreasing", "a larger ε raises every covert cap: the feasible set grows"),
               "r_j": ("non-increasing", "larger error disks worsen every robust gain: the feasible set shrinks")}


def consistency_checks(results: dict, base: dict, sweeps: Sequence[Sweep] = SWEEPS) -> list[dict]:
    """Checks of the solver, not claims of the paper: φ must be monotone along relaxations.

    A violation means a solve ended in a worse local optimum than a neighbouring point's plan,
    which is feasible here too (a solver weakness, not a property of the model).
    """
    solved = Results(results, base)
    out = []
    for sweep in sweeps:
        if sweep.key not in RELAXATIONS:
            continue
        direction, why = RELAXATIONS[sweep.key]
        for scheme in SCHEMES:
            xs, ys, _ = solved.series(sweep, scheme)
            if len(ys) < 2:
                continue
            seq = ys if direction == "non-decreasing" else [-v for v in ys]
            drop, at = largest_drop(seq)
            ok = drop <= FLAT_RTOL
            where = (f"; worst between {sweep.key} = {xs[at - 1]:g} ({ys[at - 1]:.4g}) and {xs[at]:g} "
                     f"({ys[at]:.4g}): {drop:.2%}" if drop > 0 else "")
            out.append({"id": f"monotone-{sweep.key}-{scheme}", "figure": sweep.figure,
                        "check": f"φ {direction} in {sweep.key} ({SCHEME_LABELS[scheme]})", "why": why,
                        "criterion": f"no step against the direction larger than {FLAT_RTOL:.1%}",
                        "status": "holds" if ok else "violated",
                        "numbers": f"largest step against the direction {drop:.2%}{where}"})
    return out
