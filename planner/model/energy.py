"""Rotary-wing propulsion power and energy (``propulsionpower``, ``approximatepower``,
``energyconsumption``; Zeng, Xu, Zhang 2019; docs/model.md §5). Speeds in m/s, powers in W."""

from __future__ import annotations

import numpy as np


def parasite_drag_coefficient(d0, rho, s, A):
    """½ d0 ρ s A, the parasite power's coefficient of v³, W per (m/s)³ (``propulsionpower``)."""
    return 0.5 * d0 * rho * s * A


def _blade_and_parasite(v, P0, U_tip, d0, rho, s, A):
    return P0 * (1.0 + 3.0 * v**2 / U_tip**2) + parasite_drag_coefficient(d0, rho, s, A) * v**3


def induced_power_exact(v, P1, v0):
    """Induced power P1 sqrt(sqrt(1 + v⁴/(4v0⁴)) - v²/(2v0²)), W (the middle term of ``propulsionpower``).

    Written as P1 / sqrt(sqrt(1 + x²) + x) with x = v²/(2v0²), which is the same quantity without
    the cancellation the textbook form suffers at high speed.
    """
    x = np.asarray(v, dtype=float) ** 2 / (2.0 * v0**2)
    return P1 / np.sqrt(np.sqrt(1.0 + x**2) + x)


def propulsion_power_exact(v, P0, P1, U_tip, v0, d0, rho, s, A):
    """Exact rotary-wing power P_C(v), W (``propulsionpower``); P_C(0) = P0 + P1 (hover)."""
    v = np.asarray(v, dtype=float)
    return _blade_and_parasite(v, P0, U_tip, d0, rho, s, A) + induced_power_exact(v, P1, v0)


def propulsion_power_paper(v, P0, P1, U_tip, v0, d0, rho, s, A):
    """The paper's power P_C^sec(v) = P0(1 + 3v²/U_tip²) + P1 v0/v + ½ d0 ρ s A v³, W (``approximatepower``).

    An upper bound of the exact power at every speed, infinite at v = 0 (no hovering).
    """
    v = np.asarray(v, dtype=float)
    with np.errstate(divide="ignore"):
        induced = np.where(v > 0, P1 * v0 / np.where(v > 0, v, 1.0), np.inf)
    return _blade_and_parasite(v, P0, U_tip, d0, rho, s, A) + induced


def propulsion_power(v, model, P0, P1, U_tip, v0, d0, rho, s, A):
    """Propulsion power under ``model`` = ``paper`` or ``exact``, W."""
    if model == "paper":
        return propulsion_power_paper(v, P0, P1, U_tip, v0, d0, rho, s, A)
    if model == "exact":
        return propulsion_power_exact(v, P0, P1, U_tip, v0, d0, rho, s, A)
    raise ValueError(f"energy model must be 'paper' or 'exact', got {model!r}")


def propulsion_energy(speeds, durations, model, P0, P1, U_tip, v0, d0, rho, s, A):
    """E_sum = Σ_n δk P(v_n) over all N segments, J (``energyconsumption``; docs/model.md §8.3)."""
    power = propulsion_power(speeds, model, P0, P1, U_tip, v0, d0, rho, s, A)
    return float(np.sum(np.asarray(durations, dtype=float) * power))


def propulsion_power_slope(v, model, P0, P1, U_tip, v0, d0, rho, s, A):
    """dP/dv of the propulsion power under ``model``, W per (m/s).

    Used for the α sub-problem: d/dδ [δ P(L/δ)] = P(v) - v P'(v) with v = L/δ.
    """
    v = np.asarray(v, dtype=float)
    blade_parasite = 6.0 * P0 * v / U_tip**2 + 1.5 * d0 * rho * s * A * v**2
    if model == "paper":
        with np.errstate(divide="ignore"):
            return blade_parasite - np.where(v > 0, P1 * v0 / np.where(v > 0, v, 1.0) ** 2, np.inf)
    if model == "exact":
        x = v**2 / (2.0 * v0**2)
        return blade_parasite - induced_power_exact(v, P1, v0) * v / (2.0 * v0**2 * np.sqrt(1.0 + x**2))
    raise ValueError(f"energy model must be 'paper' or 'exact', got {model!r}")


def _speed_minimizing(cost, v_max):
    """argmin of ``cost(v)`` over speeds (0, v_max], m/s."""
    from scipy.optimize import minimize_scalar  # a 1-D minimization; scipy only when asked

    return float(minimize_scalar(cost, bounds=(1e-3, v_max), method="bounded", options={"xatol": 1e-8}).x)


def minimum_power_speed(model, P0, P1, U_tip, v0, d0, rho, s, A, v_max=100.0):
    """Speed of least propulsion power, argmin_v P(v), m/s (the endurance speed; ``propulsionpower``).

    About 10.2 m/s (126.0 W) for the exact model with the default constants.
    """
    return _speed_minimizing(lambda v: float(propulsion_power(v, model, P0, P1, U_tip, v0, d0, rho, s, A)),
                             v_max)


def maximum_range_speed(model, P0, P1, U_tip, v0, d0, rho, s, A, v_max=100.0):
    """Speed of least energy per metre, argmin_v P(v)/v, m/s (the range speed)."""
    return _speed_minimizing(lambda v: float(propulsion_power(v, model, P0, P1, U_tip, v0, d0, rho, s, A)) / v,
                             v_max)
