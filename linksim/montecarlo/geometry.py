"""Error disks: uniform draws of true positions and the deterministic worst-case search.

Random points can find a violation but cannot prove the worst case (docs/model.md §10), so the
search evaluates a fixed polar grid of the disk's interior, a dense ring on its boundary, then
refines the best candidates locally (interior in polar coordinates, boundary in angle) and keeps
the best point seen. Where a second disk enters only through the distance to a point (the relay
disk, for a given warden or eavesdropper position), its extreme points are exact:
:func:`farthest_in_disk`, :func:`nearest_in_disk`. Positions in m.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy import optimize


def uniform_disk(center, radius, u_radius, u_angle):
    """Points uniform in the disk of ``radius`` around ``center`` from two U[0, 1) arrays.

    r = radius sqrt(u_radius), θ = 2π u_angle (area-uniform). Returns (x, y) arrays, m.
    """
    r = radius * np.sqrt(u_radius)
    theta = (2.0 * np.pi) * u_angle
    return center[0] + r * np.cos(theta), center[1] + r * np.sin(theta)


def uniform_disk_into(center, radius, u_radius, u_angle, out, work):
    """:func:`uniform_disk`'s points written into ``out`` (m, 2), for the draws of the inner loops.

    The same rule, r = radius sqrt(u_radius), θ = 2π u_angle, with cos θ and sin θ in single
    precision (``work``: a float32 buffer (2, m)): about three times cheaper than in double, and
    the direction is off by at most ~1e-7 rad and ~1e-7 in length, i.e. the point by ~1e-7
    radius (a micrometre at r = 5 m), far below any physical effect. ``u_radius`` is
    overwritten. Returns ``out``.
    """
    rho = np.sqrt(u_radius, out=u_radius)
    rho *= radius
    theta, trig = work[0], work[1]
    np.multiply(u_angle, 2.0 * np.pi, out=theta, casting="same_kind")
    for axis, function in ((0, np.cos), (1, np.sin)):
        column = out[:, axis]
        np.multiply(function(theta, out=trig), rho, out=column)
        column += center[axis]
    return out


def _unit_towards(origin, target):
    """Unit vectors (..., 2) from ``origin`` to ``target``; (1, 0) where the two coincide (any
    direction is then as good)."""
    d = np.asarray(target, dtype=float) - np.asarray(origin, dtype=float)
    norm = np.hypot(d[..., 0], d[..., 1])[..., None]
    safe = np.where(norm > 0, norm, 1.0)
    return np.where(norm > 0, d / safe, np.array([1.0, 0.0])), norm[..., 0]


def farthest_in_disk(center, radius, points):
    """The point(s) of the closed disk (``center`` (..., 2), ``radius``) farthest from ``points``
    (..., 2), broadcast: center + radius · unit(center - point). Exactly ``center`` for radius 0."""
    unit, _ = _unit_towards(points, center)
    return np.asarray(center, dtype=float) + radius * unit


def nearest_in_disk(center, radius, points):
    """The point(s) of the closed disk (``center`` (..., 2), ``radius``) nearest ``points``
    (..., 2), broadcast: the point itself when inside, else center + radius · unit(point - center).
    Exactly ``center`` for radius 0."""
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


def maximize_over_disk(objective: Callable[[np.ndarray], np.ndarray], center, radius,
                       rings: int = 24, angles: int = 96, boundary: int = 1440) -> DiskOptimum:
    """Maximize ``objective`` over the closed disk, separately for each of its S rows.

    ``objective(points (G, 2)) -> (S, G)``. Grid search (interior + boundary), then for each
    row a bounded L-BFGS-B refinement in polar coordinates from the best grid point and a
    bounded 1-D refinement along the boundary around the best boundary point. The returned
    value is never below the best grid value.
    """
    center = np.asarray(center, dtype=float)
    points, on_boundary = search_points(center, radius, rings, angles, boundary)
    values = np.asarray(objective(points), dtype=float)
    n_rows = values.shape[0]
    best = np.argmax(values, axis=1)
    pos = points[best].copy()
    val = values[np.arange(n_rows), best].copy()
    evaluations = len(points)
    if radius <= 0:
        return DiskOptimum(position=np.repeat(center[None], n_rows, axis=0), value=val, evaluations=evaluations)

    boundary_idx = np.flatnonzero(on_boundary)
    best_b = boundary_idx[np.argmax(values[:, boundary_idx], axis=1)]
    step = 2.0 * np.pi / len(boundary_idx)
    for s in range(n_rows):
        scale = abs(val[s]) if val[s] != 0 else 1.0

        def f_xy(p, s=s):
            return float(objective(np.asarray(p, dtype=float)[None, :])[s, 0])

        def f_polar(z, s=s):
            rho, phi = z
            return -f_xy(center + radius * rho * np.array([np.cos(phi), np.sin(phi)])) / scale

        d = pos[s] - center
        start = np.array([min(1.0, np.hypot(*d) / radius), np.arctan2(d[1], d[0])])
        res = optimize.minimize(f_polar, start, method="L-BFGS-B", bounds=[(0.0, 1.0), (None, None)],
                                options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 200})
        evaluations += res.nfev
        candidates = [(-res.fun * scale, center + radius * res.x[0] * np.array([np.cos(res.x[1]), np.sin(res.x[1])]))]

        db = points[best_b[s]] - center
        phi0 = np.arctan2(db[1], db[0])
        res_b = optimize.minimize_scalar(lambda phi: f_polar((1.0, phi)), bounds=(phi0 - step, phi0 + step),
                                         method="bounded", options={"xatol": 1e-10})
        evaluations += res_b.nfev
        candidates.append((-res_b.fun * scale, center + radius * np.array([np.cos(res_b.x), np.sin(res_b.x)])))
        for v, p in candidates:
            # recompute exactly at the point (and keep it only if it is inside the closed disk)
            if np.hypot(*(p - center)) <= radius * (1 + 1e-12):
                v = f_xy(p)
                if v > val[s]:
                    val[s], pos[s] = v, p
    return DiskOptimum(position=pos, value=val, evaluations=evaluations)
