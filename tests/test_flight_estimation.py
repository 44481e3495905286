"""The constant-velocity Kalman filter + RTS smoother on synthetic noisy tracks (seeded)."""

from __future__ import annotations

import numpy as np
import pytest

from linksim.flight.estimation import EstimationError, constant_velocity_matrices, estimate_track


def _manoeuvring_track(t):
    """Straight at 20 m/s, a 10 m/s circle of radius 40 m, and a climb: accelerations up to 2.5 m/s²."""
    x = np.where(t < 30, 20 * t, 600 + 40 * np.sin((t - 30) / 4))
    y = np.where(t < 30, 0 * t, 40 - 40 * np.cos((t - 30) / 4))
    z = 75 + 5 * np.sin(t / 15)
    return np.stack([x, y, z], axis=1)


def _rms(a, b):
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_estimate_is_much_closer_to_the_truth_than_the_telemetry(seed):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.0, 80.0, 1200))  # irregular sampling, about 15 Hz
    truth = _manoeuvring_track(t)
    noisy = truth + rng.normal(0.0, [1.5, 1.5, 2.0], size=truth.shape)
    est = estimate_track(t, noisy, horizontal_std=1.5, vertical_std=2.0, accel_std=3.0)
    raw, filt, smooth = _rms(noisy, truth), _rms(est.filtered_position, truth), _rms(est.position, truth)
    assert filt < 0.7 * raw
    assert smooth < 0.45 * raw and smooth < filt
    # the reported 1-σ is honest to within a factor of two
    err = np.abs(est.position - truth)[100:-100]
    assert 0.5 < np.mean(err) / (0.8 * np.mean(est.position_std[100:-100])) < 2.0
    # interpolation between samples stays on the track
    mid = 0.5 * (t[200:-200:50] + t[201:-199:50])
    pos, vel = est.at(mid)
    assert _rms(pos, _manoeuvring_track(mid)) < 0.6 * raw
    assert np.all(np.abs(np.linalg.norm(vel[:, :2], axis=1) - np.where(mid < 30, 20, 10)) < 3.0)


def test_deterministic_and_shapes():
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 10.0, 0.1)
    z = _manoeuvring_track(t) + rng.normal(0, 1.0, (len(t), 3))
    a = estimate_track(t, z, 1.0, 1.0)
    b = estimate_track(t, z, 1.0, 1.0)
    np.testing.assert_array_equal(a.position, b.position)
    assert a.position.shape == a.velocity.shape == a.position_std.shape == (len(t), 3)
    # two samples and repeated times are handled; unsorted input is sorted
    two = estimate_track([1.0, 0.0], [[1.0, 0, 0], [0.0, 0, 0]], 0.1, 0.1)
    assert two.t.tolist() == [0.0, 1.0] and np.all(np.isfinite(two.position))
    rep = estimate_track([0.0, 0.0, 1.0], [[0.0, 0, 0], [0.2, 0, 0], [1.0, 0, 0]], 0.5, 0.5)
    assert np.all(np.isfinite(rep.position))


def test_motion_model_matrices():
    F, Q = constant_velocity_matrices(0.5, 2.0)
    x = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    np.testing.assert_allclose(F @ x, [3.0, 4.5, 6.0, 4.0, 5.0, 6.0])
    assert Q[0, 0] == pytest.approx(4.0 * 0.5**3 / 3) and Q[0, 3] == pytest.approx(4.0 * 0.5**2 / 2)
    assert np.all(np.linalg.eigvalsh(Q) >= -1e-15)


@pytest.mark.parametrize("t, z, fragment", [
    ([0.0], [[0.0, 0.0, 0.0]], "at least 2"),
    ([0.0, 1.0], [[0.0, 0.0], [1.0, 1.0]], "expected times"),
    ([0.0, np.nan], [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]], "non-finite"),
])
def test_bad_telemetry_is_rejected(t, z, fragment):
    with pytest.raises(EstimationError, match=fragment):
        estimate_track(t, z, 1.0, 1.0)
    with pytest.raises(EstimationError, match="accel_std"):
        estimate_track([0.0, 1.0], [[0.0] * 3, [1.0] * 3], 1.0, 1.0, accel_std=0.0)
