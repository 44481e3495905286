"""Error disks: uniform draws of true positions and the deterministic worst-case search.

Random points can find a violation but cannot prove the worst case (docs/model.md §10), so the
search is a deterministic grid with local refinement (:func:`maximize_over_disks`). Where a second
disk enters only through the distance to a point (the relay disk, for a given warden or
eavesdropper position), its extreme points are exact: :func:`farthest_in_disk`,
:func:`nearest_in_disk`. Positions in m.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np


def uniform_disk(center, radius, u_radius, u_angle):
    """Points uniform in the disk of ``radius`` around ``center`` from two U[0, 1) arrays.

    r = radius sqrt(u_radius), θ = 2π u_angle (area-uniform). Returns (x, y) arrays, m.
    """
    r = radius * np.sqrt(u_radius)
    theta = (2.0 * np.pi) * u_angle
    return center[0] + r * np.cos(theta), center[1] + r * np.sin(theta)


def uniform_disk_into(center, radius, u_radius, u_angle, out, work=None):
    """:func:`uniform_disk`'s points for the draws of the inner loops, written into ``out``.

    The same rule, r = radius sqrt(u_radius), θ = 2π u_angle, with the angle, its cosine and its
    sine in the precision of ``u_angle``. ``u_radius`` is float64 (m,) and ``out`` a float64 (2, m)
    buffer, so each coordinate is contiguous; ``u_radius``, ``u_angle`` and ``work`` are
    overwritten. Two uses:

    - ``u_angle`` float64 and no ``work``: :func:`uniform_disk`'s points bit for bit;
    - ``u_angle`` and ``work`` float32 (m,): about three times cheaper; the direction is off by
      ~1e-7 rad and ~1e-7 in length, the point by ~1e-7 radius (a micrometre at 5 m), far below
      any physical effect.

    Returns the (m, 2) view ``out.T``, m.
    """
    rho = np.sqrt(u_radius, out=u_radius)
    rho *= radius
    theta = np.multiply(u_angle, u_angle.dtype.type(2.0 * np.pi), out=u_angle)
    for axis, function in ((0, np.cos), (1, np.sin)):
        row = np.multiply(function(theta, out=out[axis] if work is None else work), rho, out=out[axis])
        row += center[axis]
    return out.T


def _unit_towards(origin, target):
    """Unit vectors (..., 2) from ``origin`` to ``target``; (1, 0) where the two coincide (any
    direction is then as good)."""
    d = np.asarray(target, dtype=float) - np.asarray(origin, dtype=float)
    norm = np.hypot(d[..., 0], d[..., 1])[..., None]
    safe = np.where(norm > 0, norm, 1.0)
    return np.where(norm > 0, d / safe, np.array([1.0, 0.0])), norm[..., 0]


def _center_of_zero_disk(center, points):
    """``center`` broadcast against ``points`` (a new array): what :func:`farthest_in_disk` and
    :func:`nearest_in_disk` return for radius 0, where center + 0 · unit is exactly ``center``,
    without computing the directions (the worst-case search asks for millions of them when the
    relay has no error disk)."""
    center = np.asarray(center, dtype=float)
    return np.array(np.broadcast_to(center, np.broadcast_shapes(center.shape, np.shape(points))))


def farthest_in_disk(center, radius, points):
    """The point(s) of the closed disk (``center`` (..., 2), ``radius``) farthest from ``points``
    (..., 2), broadcast: center + radius · unit(center - point). Exactly ``center`` for radius 0."""
    if np.ndim(radius) == 0 and radius == 0:
        return _center_of_zero_disk(center, points)
    unit, _ = _unit_towards(points, center)
    return np.asarray(center, dtype=float) + radius * unit


def nearest_in_disk(center, radius, points):
    """The point(s) of the closed disk (``center`` (..., 2), ``radius``) nearest ``points``
    (..., 2), broadcast: the point itself when inside, else center + radius · unit(point - center).
    Exactly ``center`` for radius 0."""
    if np.ndim(radius) == 0 and radius == 0:
        return _center_of_zero_disk(center, points)
    unit, norm = _unit_towards(center, points)
    return np.asarray(center, dtype=float) + np.minimum(radius, norm)[..., None] * unit


def search_points(center, radius, rings: int, angles: int, boundary: int) -> tuple[np.ndarray, np.ndarray]:
    """Candidate points: the center, ``rings`` interior rings of ``angles`` points (staggered),
    and ``boundary`` points on the circle. Returns (points (G, 2), on_boundary mask (G,))."""
    center = np.asarray(center, dtype=float)
    pts = [center[None, :]]
    for k in range(1, rings + 1):
        r = radius * k / (rings + 1)
        phi = 2.0 * np.pi * (np.arange(angles) + 0.5 * (k % 2)) / angles
        pts.append(center + r * np.stack([np.cos(phi), np.sin(phi)], axis=-1))
    phi = 2.0 * np.pi * np.arange(boundary) / boundary
    pts.append(center + radius * np.stack([np.cos(phi), np.sin(phi)], axis=-1))
    points = np.concatenate(pts)
    on_boundary = np.zeros(len(points), dtype=bool)
    on_boundary[-boundary:] = True
    return points, on_boundary


@dataclass(frozen=True)
class DiskOptimum:
    """The maximizer of a per-slot objective over a disk: positions (S, 2) m, values (S,)."""

    position: np.ndarray
    value: np.ndarray
    evaluations: int


#: Golden-section and compass iterations of :func:`maximize_over_disks` (each one evaluation of all rows).
_GOLDEN_ITERATIONS = 60
_COMPASS_ITERATIONS = 200
_COMPASS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])


def _into_disk(offsets, radius):
    """Offsets (..., 2) pulled back onto the closed disk of ``radius`` around the origin."""
    norm = np.hypot(offsets[..., 0], offsets[..., 1])[..., None]
    return np.where(norm > radius, offsets * (radius / np.where(norm > 0, norm, 1.0)), offsets)


def _golden_along_boundary(at, radius, phi, step):
    """(offsets (S, 2), values (S,)): golden-section search of ``at`` in the angle along the
    boundary circle, bracketing each row's angle ``phi`` by ±``step`` (2 + _GOLDEN_ITERATIONS
    evaluations of all rows)."""
    lo, hi = phi - step, phi + step
    g = (np.sqrt(5.0) - 1.0) / 2.0

    def on_circle(angle):
        return (radius * np.stack([np.cos(angle), np.sin(angle)], axis=-1))[:, None, :]

    c, d = hi - g * (hi - lo), lo + g * (hi - lo)
    fc, fd = at(on_circle(c))[:, 0], at(on_circle(d))[:, 0]
    for _ in range(_GOLDEN_ITERATIONS):
        left = fc > fd  # the maximum lies in [lo, d]
        hi, lo = np.where(left, d, hi), np.where(left, lo, c)
        new = np.where(left, hi - g * (hi - lo), lo + g * (hi - lo))
        f_new = at(on_circle(new))[:, 0]
        c, d, fc, fd = (np.where(left, new, d), np.where(left, c, new),
                        np.where(left, f_new, fd), np.where(left, fc, f_new))
    return on_circle(np.where(fc > fd, c, d))[:, 0, :], np.maximum(fc, fd)


def _compass_search(at, radius, pos, val, first_step):
    """(offsets (S, 2), values (S,), evaluations): compass search of ``at`` from each row's
    ``pos`` (value ``val``), steps halving on failure, every candidate inside the disk."""
    rows = np.arange(len(pos))
    h = np.full(len(pos), first_step)
    cur_pos, cur_val, evaluations = pos.copy(), val.copy(), 0
    for _ in range(_COMPASS_ITERATIONS):
        evaluations += len(_COMPASS)
        trial = _into_disk(cur_pos[:, None, :] + h[:, None, None] * _COMPASS[None], radius)
        v = at(trial)
        k = np.argmax(v, axis=1)
        better = v[rows, k] > cur_val
        cur_pos = np.where(better[:, None], trial[rows, k], cur_pos)
        cur_val = np.where(better, v[rows, k], cur_val)
        h = np.where(better, h, 0.5 * h)
        if np.all(h < 1e-12 * radius):
            break
    return cur_pos, cur_val, evaluations


def maximize_over_disks(objective: Callable[[np.ndarray], np.ndarray], centers, radius,
                        rings: int = 24, angles: int = 96, boundary: int = 1440) -> DiskOptimum:
    """Maximize row s of ``objective`` over the closed disk of ``radius`` around ``centers[s]``,
    all S rows at once (one disk per row, e.g. the relay's disk around each waypoint).

    ``objective(points (S, G, 2)) -> (S, G)``, points in m. The grid of :func:`search_points`
    around every centre, then, vectorized over the rows, a golden-section search along the
    boundary around each row's best boundary point and a compass search (steps halving on
    failure) from each row's best grid point, every candidate inside the disk. The returned value
    is never below the best grid value. The refinements cost a few hundred evaluations of all rows
    together, whatever the number of rows.
    """
    centers = np.asarray(centers, dtype=float)
    rows = np.arange(len(centers))
    offsets, on_boundary = search_points((0.0, 0.0), radius, rings, angles, boundary)

    def at(off):  # (S, k, 2) offsets -> (S, k) values
        return np.asarray(objective(centers[:, None, :] + off), dtype=float)

    values = at(np.broadcast_to(offsets, (len(centers),) + offsets.shape))
    best = np.argmax(values, axis=1)
    pos, val = offsets[best].copy(), values[rows, best].copy()
    evaluations = len(offsets)
    if radius <= 0:
        return DiskOptimum(position=centers.copy(), value=val, evaluations=evaluations)

    b_idx = np.flatnonzero(on_boundary)
    b_best = offsets[b_idx[np.argmax(values[:, b_idx], axis=1)]]
    b_off, b_val = _golden_along_boundary(at, radius, np.arctan2(b_best[:, 1], b_best[:, 0]), 2.0 * np.pi / len(b_idx))
    cur_pos, cur_val, n_compass = _compass_search(at, radius, pos, val, radius / (rings + 1))
    evaluations += 2 + _GOLDEN_ITERATIONS + n_compass
    for off_c, val_c in ((b_off, b_val), (cur_pos, cur_val)):
        take = val_c > val
        pos, val = np.where(take[:, None], off_c, pos), np.where(take, val_c, val)
    return DiskOptimum(position=centers + pos, value=val, evaluations=evaluations)
