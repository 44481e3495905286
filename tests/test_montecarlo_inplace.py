"""The kernels' in-place helpers give the numbers of the functions they stand for, bit for bit
(the check documents are pinned to the last digit), and a radius-0 disk gives its centre
exactly as the general formula does."""

from __future__ import annotations

import numpy as np

from linksim.montecarlo.disks import farthest_in_disk, nearest_in_disk, uniform_disk, uniform_disk_into
from linksim.montecarlo.physics import (
    Radio, link_capacity, link_capacity_into, phase1_instantaneous_rate, phase1_rate_into, relay_ground_gain,
    relay_ground_gain_into,
)

RADIO = Radio(sigma2=10 ** -11, P_J_max=1.0, beta0=10 ** -6, eta=3.5, H=100.0, eps=0.01, B=1e6, psi=10 ** -11,
              q_S=(0.0, 0.0), q_D=(1000.0, 0.0), q_W=(300.0, 400.0), r_W=30.0, q_E=(700.0, -300.0), r_E=20.0)
M = 4099  # not a multiple of any SIMD width


def _points(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-500.0, 1500.0, (M, 2))


def test_relay_ground_gain_into_is_bit_identical():
    ground, relays = _points(1), _points(2)
    out, work = np.empty(M), np.empty(M)
    for relay in (relays[7], relays):  # one relay position, and one per ground node
        expected = relay_ground_gain(RADIO, relay, ground)
        got = relay_ground_gain_into(RADIO, relay, ground[:, 0].copy(), ground[:, 1].copy(), out, work)
        assert np.array_equal(got, expected) and got is out
    # negative control: the same law summed in another order is not bit-identical everywhere
    d = relays - ground
    other = RADIO.beta0 / (d[:, 0] ** 2 + (d[:, 1] ** 2 + RADIO.H ** 2))
    assert not np.array_equal(other, relay_ground_gain(RADIO, relays, ground))


def test_rate_helpers_are_bit_identical():
    rng = np.random.default_rng(3)
    gain, h, u = rng.uniform(1e-12, 1e-9, M), rng.exponential(RADIO.psi, M), rng.uniform(0.0, RADIO.P_J_max, M)
    expected = link_capacity(0.7, gain, RADIO.sigma2, RADIO.B)
    assert np.array_equal(link_capacity_into(0.7, gain.copy(), RADIO.sigma2, RADIO.B, np.empty(M)), expected)
    P_S, g_SR = np.float64(0.3), np.float64(2.5e-10)
    for P_J in (RADIO.P_J_max, u):
        expected = phase1_instantaneous_rate(P_S, g_SR, P_J, h, RADIO.sigma2, RADIO.B)
        got = phase1_rate_into(P_S * g_SR, P_J, h, RADIO.sigma2, RADIO.B, np.empty(M))
        assert np.array_equal(got, expected)


def test_uniform_disk_into_in_double_precision_is_bit_identical():
    rng = np.random.default_rng(4)
    u1, u2 = rng.random(M), rng.random(M)
    x, y = uniform_disk(np.asarray(RADIO.q_W), RADIO.r_W, u1, u2)
    out = uniform_disk_into(np.asarray(RADIO.q_W), RADIO.r_W, u1.copy(), u2.copy(), np.empty((2, M)))
    assert np.array_equal(out[:, 0], x) and np.array_equal(out[:, 1], y)


def test_zero_radius_disk_is_its_centre_as_the_formula_gives():
    centers, points = _points(5)[:50, None, :], _points(6)[None, :300, :]
    for function in (farthest_in_disk, nearest_in_disk):
        got = function(centers, 0.0, points)
        # the general formula, centre + 0 · unit, taken with a radius that is zero but not the literal 0
        formula = function(centers, np.zeros(1), points)
        assert got.shape == formula.shape == (50, 300, 2)
        assert np.array_equal(got, formula) and np.array_equal(got, np.broadcast_to(centers, got.shape))
        assert not np.array_equal(function(centers, 1e-3, points), got)  # negative control: a real disk moves it
