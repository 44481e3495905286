"""Error disks: uniform draws of true positions and the deterministic worst-case search.

Random points can find a violation but cannot prove the worst case (docs/model.md §10), so the
search evaluates a fixed polar grid of the disk's interior, a dense ring on its boundary, then
refines the best candidates locally (interior in polar coordinates, boundary in angle) and keeps
the best point seen. Positions in m.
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
