"""What the flight did to the link and the battery: the energy, covertness, secrecy and rate
checks of a flight (``requirement`` names follow docs/interfaces.md).

- ``energy``: battery energy drawn over [t0, t0+T] (BATTERY_STATUS ``energy_consumed``,
  hJ) against the plan's E_sum under ``energy_model`` (the model the vehicle's power draw
  follows), |relative error| <= ``energy_rtol``. INCONCLUSIVE when the battery reports no
  energy or does not cover the window.
- ``covertness``: the robust covert constraint ``P2b`` re-evaluated at the flown positions and
  altitudes with the planner's model: the effective tolerance
  ε_flown(n) = P_S(n) |h̄_SW^sec|² / (P̂ |h_RW^sec(p_n)|²) = 1 - DEP_lower(n) must stay
  <= ε (1 + ``covert_rtol``) in every phase-1 slot, by default at zero tolerance (ε itself).
  Moving the relay away from the warden weakens the jamming it receives, so a plan with P_S at
  its covert cap and r_R = 0 has no slack against its own tracking error and fails here; a plan
  solved with r_R > 0 has that slack for any flown position within r_R.
- ``secrecy``: the phase-2 secrecy rate ((1-α)/N2) Σ [R2^sec(n)]^+ re-evaluated at the flown
  positions must be >= the planned value (1 - ``secrecy_rtol``).
- ``rate_avg``: R̄ re-evaluated at the flown positions (``Averatelowerbound``, both phases)
  must be >= the planned R̄ (1 - ``secrecy_rtol``).

The covertness, secrecy and rate checks use :mod:`planner.model` — the planner's own bound
functions — on purpose: the question is whether the flown path still satisfies the planner's
constraints, not whether the model is right (that is the Monte-Carlo verifier's question).
"""

from __future__ import annotations

import numpy as np

from linksim.flight.flown_path import FlownPath
from planner import model
from foundation.verdicts import FAIL, INCONCLUSIVE, PASS, CheckEntry


def energy_check(f: FlownPath, E_flown: float | None, E_ref: float) -> CheckEntry:
    """Battery energy over the schedule within ``energy_rtol`` of the plan's E_sum."""
    tol = f.tolerances
    if E_flown is None:
        return CheckEntry("energy", "energy", INCONCLUSIVE, None, None,
                          "the battery reported no energy counter over the schedule window")
    rel = (E_flown - E_ref) / E_ref
    return CheckEntry(
        "energy", "energy", PASS if abs(rel) <= tol.energy_rtol else FAIL, None,
        tol.energy_rtol - abs(rel),
        f"battery drew {E_flown:.0f} J over the schedule, the plan's E_sum ({tol.energy_model} "
        f"model) is {E_ref:.0f} J: {rel:+.2%} (tolerance {tol.energy_rtol:.0%})",
        {"value": float(E_flown), "tolerance": tol.energy_rtol, "unit": "J", "margin_unit": "relative",
         "reference": float(E_ref)})


def covertness_check(f: FlownPath) -> CheckEntry:
    """The robust covert constraint ``P2b`` at the flown positions: λ(n) <= ε (1 + ``covert_rtol``)."""
    sc, eps_flown = f.plan.scenario, f.flown.detection_ratio
    ratio = eps_flown / sc.eps
    k = int(np.argmax(ratio))
    limit = 1 + f.tolerances.covert_rtol
    return CheckEntry(
        "covertness", "covertness", PASS if ratio[k] <= limit else FAIL, k + 1, limit - ratio[k],
        f"robust covert constraint at the flown positions: worst slot {k + 1} has "
        f"1 - DEP = {eps_flown[k]:.5g} = {ratio[k]:.4f} ε (planned "
        f"{(1 - f.planned.dep_lower[k]) / sc.eps:.4f} ε; tolerance {limit:.4f} ε)",
        {"value": float(ratio[k]), "tolerance": float(limit), "unit": "ε", "warden": "robust-radiometer"})


def secrecy_check(f: FlownPath) -> CheckEntry:
    """The phase-2 term of R̄ at the flown positions >= the planned one (1 - ``secrecy_rtol``)."""
    tol, N1 = f.tolerances, f.plan.scenario.N1
    planned = float(model.phase2_average_rate(f.plan.design.alpha, f.planned.R2))
    flown = f.flown.phase2_rate
    k = int(np.argmax(f.planned.R2 - f.flown.R2))
    rel = flown / planned - 1 if planned > 0 else 0.0
    return CheckEntry(
        "secrecy", "secrecy", PASS if rel >= -tol.secrecy_rtol else FAIL, N1 + k + 1, rel + tol.secrecy_rtol,
        f"phase-2 secrecy rate at the flown positions {flown / 1e6:.4f} Mbit/s vs "
        f"planned {planned / 1e6:.4f} Mbit/s ({rel:+.2%}; tolerance -{tol.secrecy_rtol:.0%}); "
        f"largest per-slot drop in slot {N1 + k + 1}",
        {"value": float(flown), "tolerance": tol.secrecy_rtol, "unit": "bit/s", "margin_unit": "relative"})


def rate_avg_check(f: FlownPath) -> CheckEntry:
    """R̄ at the flown positions >= the planned R̄ (1 - ``secrecy_rtol``); the worst slot is in the
    phase whose term bounds R̄."""
    tol, N1, planned, flown = f.tolerances, f.plan.scenario.N1, f.planned, f.flown
    rel = flown.rate_avg / planned.rate_avg - 1 if planned.rate_avg > 0 else 0.0
    if flown.phase1_rate <= flown.phase2_rate:  # R̄ is bound by phase 1
        worst = int(np.argmax(planned.R1 - flown.R1)) + 1
    else:
        worst = N1 + int(np.argmax(planned.R2 - flown.R2)) + 1
    return CheckEntry(
        "rate_avg", "rate_avg", PASS if rel >= -tol.secrecy_rtol else FAIL, worst, rel + tol.secrecy_rtol,
        f"R̄ at the flown positions {flown.rate_avg / 1e6:.4f} Mbit/s vs planned "
        f"{planned.rate_avg / 1e6:.4f} Mbit/s ({rel:+.2%}; tolerance -{tol.secrecy_rtol:.0%})",
        {"value": float(flown.rate_avg), "tolerance": tol.secrecy_rtol, "unit": "bit/s", "margin_unit": "relative"})
