"""Discretization of the flight (docs/model.md §1).

N = N1 + N2 slots and N+1 waypoints q[0..N], q[0] = q^I, q[N] = q^F. Slot n (1..N) has the
relay at q[n]; segment n (q[n-1] -> q[n]) lasts δ1 = αT/N1 for n <= N1, δ2 = (1-α)T/N2 after.
"""

from __future__ import annotations

import numpy as np


def slot_durations(alpha, T, N1, N2):
    """Slot lengths (δ1, δ2) = (αT/N1, (1-α)T/N2), in s (paper §II-A, below ``fig_model``)."""
    alpha = np.asarray(alpha, dtype=float)
    return alpha * T / N1, (1.0 - alpha) * T / N2


def segment_durations(alpha, T, N1, N2):
    """Duration of every segment n = 1..N, shape (N,), in s: N1 values δ1 then N2 values δ2."""
    delta1, delta2 = slot_durations(alpha, T, N1, N2)
    return np.concatenate([np.full(N1, float(delta1)), np.full(N2, float(delta2))])


def segment_lengths(waypoints):
    """Horizontal length |q[n] - q[n-1]| of each segment, shape (..., N), in m."""
    waypoints = np.asarray(waypoints, dtype=float)
    return np.linalg.norm(np.diff(waypoints, axis=-2), axis=-1)


def segment_speeds(waypoints, alpha, T, N1, N2):
    """Speed |v_R(n)| = |q[n] - q[n-1]| / δk of each segment, shape (N,), in m/s (``P1f``/``P1g``)."""
    return segment_lengths(waypoints) / segment_durations(alpha, T, N1, N2)


def segment_velocities(waypoints, alpha, T, N1, N2):
    """Average velocity v_R(n) = (q[n] - q[n-1]) / δk of each segment, shape (N, 2), m/s."""
    waypoints = np.asarray(waypoints, dtype=float)
    return np.diff(waypoints, axis=0) / segment_durations(alpha, T, N1, N2)[:, None]


def segment_air_speeds(waypoints, alpha, T, N1, N2, wind=(0.0, 0.0)):
    """Air speed |v_R(n) - w| of each segment in the mean wind w (plan frame), shape (N,), m/s.

    Propulsion power follows the air speed (docs/model.md §14); the speed limit V_max bounds the
    ground speed :func:`segment_speeds`. In still air this is :func:`segment_speeds`, bit for bit.
    """
    wind = np.asarray(wind, dtype=float)
    if not np.any(wind):
        return segment_speeds(waypoints, alpha, T, N1, N2)
    return np.linalg.norm(segment_velocities(waypoints, alpha, T, N1, N2) - wind, axis=1)


def transition_accelerations(waypoints, alpha, T, N1, N2):
    """Acceleration implied at each interior waypoint q[1..N-1], shape (N-1,), m/s².

    |v_R(n+1) - v_R(n)| / ((δ_n + δ_{n+1}) / 2): the velocity change between consecutive
    segments over the time between their midpoints. The paper's model changes velocity
    instantly at every waypoint; a multicopter cannot exceed its acceleration limit, so the
    planner's optional ``a_max`` bounds this (not in the paper; docs/model.md has no dynamics).
    """
    return waypoint_accelerations(waypoints, segment_durations(alpha, T, N1, N2))


def waypoint_accelerations(waypoints, durations):
    """:func:`transition_accelerations` for explicit segment durations (N,), s -> (N-1,) m/s²."""
    waypoints = np.asarray(waypoints, dtype=float)
    durations = np.asarray(durations, dtype=float)
    velocity = np.diff(waypoints, axis=0) / durations[:, None]
    dv = np.linalg.norm(np.diff(velocity, axis=0), axis=1)
    return dv / (0.5 * (durations[1:] + durations[:-1]))
