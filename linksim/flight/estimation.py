"""The flown trajectory from noisy position telemetry: a constant-velocity Kalman filter and
Rauch-Tung-Striebel smoother (filterpy).

State x = (px, py, pz, vx, vy, vz) in plan coordinates (m, m/s); measurements are positions
(px, py, pz) at irregular times, e.g. GLOBAL_POSITION_INT converted by
:mod:`linksim.flight.geodesy`. The motion model is the discretized white-noise-acceleration
model: over a step dt, F = [[I, dt I], [0, I]] and, per axis,
Q = q [[dt³/3, dt²/2], [dt²/2, dt]] with spectral density q = σ_a² (σ_a, m/s², the size of
the accelerations the vehicle makes). The measurement noise R = diag(σ_h², σ_h², σ_v²).

The verification runs after landing, so the whole record is available: the forward filter is
followed by the RTS smoother, which uses later samples as well (a lower error than the filter
alone; both are returned). filterpy trap: ``update(z)`` with an
explicit H skips reshaping z, so measurements are always passed as (3, 1) columns here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter


class EstimationError(ValueError):
    """Telemetry is too short or malformed to estimate a trajectory; ``str(err)`` is one line."""


@dataclass(frozen=True)
class TrackEstimate:
    """An estimated trajectory sampled at the measurement times (plan coordinates)."""

    t: np.ndarray  # (M,) s, non-decreasing
    position: np.ndarray  # (M, 3) m, smoothed
    velocity: np.ndarray  # (M, 3) m/s
    position_std: np.ndarray  # (M, 3) m, 1-σ from the state covariance
    filtered_position: np.ndarray  # (M, 3) m, the forward filter alone

    def covers(self, t_start: float, t_end: float) -> bool:
        """True if the record spans [t_start, t_end]."""
        return bool(len(self.t)) and self.t[0] <= t_start and self.t[-1] >= t_end

    def at(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Position (..., 3) and velocity (..., 3) at times ``t`` (s).

        Positions are interpolated with the cubic Hermite spline of the smoothed positions and
        velocities (consistent with the constant-velocity model); times outside the record are
        clamped to its ends.
        """
        t = np.clip(np.asarray(t, dtype=float), self.t[0], self.t[-1])
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2)
        t0, t1 = self.t[k], self.t[k + 1]
        h = t1 - t0
        safe_h = np.where(h > 0, h, 1.0)
        s = np.where(h > 0, (t - t0) / safe_h, 0.0)[..., None]
        p0, p1 = self.position[k], self.position[k + 1]
        v0, v1 = self.velocity[k] * safe_h[..., None], self.velocity[k + 1] * safe_h[..., None]
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        pos = h00 * p0 + h10 * v0 + h01 * p1 + h11 * v1
        vel = (1 - s) * self.velocity[k] + s * self.velocity[k + 1]
        return pos, vel


def constant_velocity_matrices(dt: float, accel_std: float) -> tuple[np.ndarray, np.ndarray]:
    """F and Q of the 3-D constant-velocity model over a step ``dt`` (s); see the module doc."""
    eye = np.eye(3)
    F = np.block([[eye, dt * eye], [np.zeros((3, 3)), eye]])
    q = accel_std**2
    Q = q * np.block([[dt**3 / 3 * eye, dt**2 / 2 * eye], [dt**2 / 2 * eye, dt * eye]])
    return F, Q


def estimate_track(t, positions, horizontal_std: float, vertical_std: float,
                   accel_std: float = 3.0) -> TrackEstimate:
    """Estimate the flown trajectory from position measurements.

    ``t`` (M,) in s (sorted here; duplicate times are kept, a zero step predicts nothing),
    ``positions`` (M, 3) in m, ``horizontal_std`` / ``vertical_std`` the measurement noise 1-σ
    in m, ``accel_std`` the white-noise acceleration σ_a in m/s².
    """
    t = np.asarray(t, dtype=float)
    z = np.asarray(positions, dtype=float)
    if t.ndim != 1 or z.shape != (len(t), 3):
        raise EstimationError(f"telemetry: expected times (M,) and positions (M, 3), got "
                              f"{t.shape} and {z.shape}")
    if len(t) < 2:
        raise EstimationError(f"telemetry: {len(t)} position sample(s), need at least 2")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(z))):
        raise EstimationError("telemetry: non-finite times or positions")
    for name, value in (("horizontal_std", horizontal_std), ("vertical_std", vertical_std),
                        ("accel_std", accel_std)):
        if not (np.isfinite(value) and value > 0):
            raise EstimationError(f"{name} must be > 0, got {value!r}")
    order = np.argsort(t, kind="stable")
    t, z = t[order], z[order]

    kf = KalmanFilter(dim_x=6, dim_z=3)
    kf.H = np.hstack([np.eye(3), np.zeros((3, 3))])
    kf.R = np.diag([horizontal_std**2, horizontal_std**2, vertical_std**2])
    kf.x = np.concatenate([z[0], np.zeros(3)]).reshape(6, 1)
    # velocity unknown at the start: a prior wide enough for any multirotor (50 m/s 1-σ)
    kf.P = np.diag([horizontal_std**2, horizontal_std**2, vertical_std**2, 2500.0, 2500.0, 2500.0])

    M = len(t)
    Fs, Qs = np.empty((M, 6, 6)), np.empty((M, 6, 6))
    Fs[0], Qs[0] = np.eye(6), np.zeros((6, 6))  # step 0 predicts nothing: z[0] updates the prior
    for k in range(1, M):
        Fs[k], Qs[k] = constant_velocity_matrices(t[k] - t[k - 1], accel_std)
    # measurements as (dim_z, 1) columns: see the module docstring
    xs, Ps, _, _ = kf.batch_filter(z.reshape(M, 3, 1), Fs=Fs, Qs=Qs)
    filtered = xs[:, :3, 0].copy()
    xs, Ps, _, _ = kf.rts_smoother(xs, Ps, Fs, Qs)
    xs = xs[:, :, 0]
    std = np.sqrt(np.clip(np.diagonal(Ps, axis1=1, axis2=2)[:, :3], 0.0, None))
    return TrackEstimate(t=t, position=xs[:, :3].copy(), velocity=xs[:, 3:].copy(),
                         position_std=std, filtered_position=filtered)
