"""Every model function against hand-computed values (docs/model.md §2–§6)."""

import math

import numpy as np
import pytest

from planner import model
from planner.design import propulsion_constants
from planner.scenario import DEFAULT

PROP = propulsion_constants(DEFAULT)


def test_air_to_ground_gain_is_free_space_los():
    # d² = 30² + 40² = 2500, + H² = 5625 -> 8125
    assert model.air_to_ground_gain([0.0, 0.0], [30.0, 40.0], 75.0, 1e-3) == pytest.approx(1.2307692307692e-7)
    # vectorized over slots
    q = np.array([[0.0, 0.0], [30.0, 40.0]])
    assert model.air_to_ground_gain(q, [30.0, 40.0], 75.0, 1e-3) == pytest.approx([1.2307692307692e-7, 1e-3 / 5625])


def test_ground_to_ground_and_robust_warden_gains():
    # |q_S - q_W| = sqrt(150² + 50²) = 158.114 m, η = 2.1
    assert model.ground_to_ground_mean_gain((200, 500), (350, 450), 1e-3, 2.1) == pytest.approx(2.41081003690603e-08)
    assert model.robust_source_warden_gain((200, 500), (350, 450), 15, 1e-3, 2.1) == pytest.approx(2.972133363585413e-08)
    # warden pushed 15 m further from a relay at (350, 350): (100 + 15)² + 75²
    assert model.robust_relay_warden_gain([350, 350], (350, 450), 15, 75, 1e-3) == pytest.approx(5.3050397877984086e-08)
    with pytest.raises(ValueError):
        model.robust_source_warden_gain((0, 0), (10, 0), 10, 1e-3, 2.1)


def test_robust_eavesdropper_gain_keeps_the_positive_part():
    # 10 m from q̂_E, inside r_E = 15: the worst case is directly below the relay (docs/model.md §2)
    assert model.robust_relay_eavesdropper_gain([350, 210], (350, 200), 15, 75, 1e-3) == pytest.approx(1e-3 / 75**2)
    # 60 m away: (60 - 15)² + 75²
    assert model.robust_relay_eavesdropper_gain([350, 260], (350, 200), 15, 75, 1e-3) == pytest.approx(1.30718954248366e-07)


def test_covert_cap_and_dep():
    g_sw, g_rw = 2.972133363585413e-08, 5.3050397877984086e-08
    cap = model.covert_power_cap(g_sw, g_rw, 0.01, 1.0)
    assert cap == pytest.approx(0.017849265624469524)
    # at the cap the DEP is exactly 1 - ε; at half the cap 1 - ε/2
    assert model.detection_error_probability(cap, g_sw, g_rw, 1.0) == pytest.approx(0.99)
    assert model.detection_error_probability(cap / 2, g_sw, g_rw, 1.0) == pytest.approx(0.995)
    # a source louder than the whole jamming range is detected perfectly: DEP 0, not negative
    assert model.detection_error_probability(1e3, g_sw, g_rw, 1.0) == 0.0


def test_rates():
    g = 1e-3 / (100**2 + 75**2)
    assert model.phase1_rate_lower_bound(0.5, g, 1.0, 1e-13, 1e-12, 1e6) == pytest.approx(14828330.35270183)
    assert model.jamming_power_in_rate(1.0, "mean") == 0.5
    assert model.phase1_rate_lower_bound(0.5, g, 0.5, 1e-13, 1e-12, 1e6) == pytest.approx(14895442.294425089)
    with pytest.raises(ValueError):
        model.jamming_power_in_rate(1.0, "median")
    gd, ge = 1e-3 / 75**2, 1e-3 / (200**2 + 75**2)
    assert model.phase2_secrecy_rate_lower_bound(1.0, gd, ge, 1e-12, 1e6) == pytest.approx(3019841.8511147853)
    # eavesdropper better than destination: negative, and R̄ takes the positive part
    assert model.phase2_secrecy_rate_lower_bound(1.0, ge, gd, 1e-12, 1e6) < 0
    R1, R2 = np.array([4.0, 6.0]), np.array([-2.0, 10.0])
    assert model.average_rate_lower_bound(0.5, R1, R2) == pytest.approx(min(0.5 * 5.0, 0.5 * 5.0))
    assert model.average_rate_lower_bound(0.25, R1, R2) == pytest.approx(0.25 * 5.0)


def test_propulsion_power_checks_of_model_md():
    # P(0) = P0 + P1 = 168.48 W
    assert model.propulsion_power_exact(0.0, **PROP) == pytest.approx(168.4842)
    # hand-computed at 10 m/s and 30 m/s
    assert model.propulsion_power_exact(10.0, **PROP) == pytest.approx(126.02907406639233)
    assert model.propulsion_power_paper(10.0, **PROP) == pytest.approx(126.47964161666667)
    assert model.propulsion_power_exact(30.0, **PROP) == pytest.approx(356.28397511565674)
    # the paper's approximation is an upper bound everywhere and infinite at hover
    v = np.linspace(0.1, 60, 600)
    assert np.all(model.propulsion_power_paper(v, **PROP) >= model.propulsion_power_exact(v, **PROP))
    assert model.propulsion_power_paper(0.0, **PROP) == np.inf
    # minimum ~126.00 W near 10.2 m/s (docs/model.md §5)
    grid = np.linspace(5, 15, 100001)
    p = model.propulsion_power_exact(grid, **PROP)
    assert grid[p.argmin()] == pytest.approx(10.21, abs=0.02)
    assert p.min() == pytest.approx(126.0, abs=0.02)
    with pytest.raises(ValueError):
        model.propulsion_power(10.0, "bogus", **PROP)


@pytest.mark.parametrize("kind", ["paper", "exact"])
def test_propulsion_slope_matches_finite_differences(kind):
    v = np.linspace(0.5, 40, 50)
    h = 1e-6
    numeric = (model.propulsion_power(v + h, kind, **PROP) - model.propulsion_power(v - h, kind, **PROP)) / (2 * h)
    assert model.propulsion_power_slope(v, kind, **PROP) == pytest.approx(numeric, rel=1e-6, abs=1e-6)


def test_geometry_and_energy():
    waypoints = np.array([[0, 0], [30, 40], [30, 40], [60, 80]], dtype=float)
    assert model.segment_lengths(waypoints) == pytest.approx([50, 0, 50])
    d1, d2 = model.slot_durations(0.25, 100, 1, 2)
    assert (d1, d2) == pytest.approx((25.0, 37.5))
    assert model.segment_durations(0.25, 100, 1, 2) == pytest.approx([25, 37.5, 37.5])
    speeds = model.segment_speeds(waypoints, 0.25, 100, 1, 2)
    assert speeds == pytest.approx([2.0, 0.0, 50 / 37.5])
    # hover segment: infinite under the paper's model, P(0) under the exact one
    assert model.propulsion_energy(speeds, [25, 37.5, 37.5], "paper", **PROP) == math.inf
    expected = (25 * model.propulsion_power_exact(2.0, **PROP) + 37.5 * 168.4842
                + 37.5 * model.propulsion_power_exact(50 / 37.5, **PROP))
    assert model.propulsion_energy(speeds, [25, 37.5, 37.5], "exact", **PROP) == pytest.approx(expected)


def test_efficiency():
    assert model.covert_secure_energy_efficiency(2e6, 1e4) == 200.0
    assert model.bits_per_joule(2e6, 100.0, 1e4) == 2e4


def test_transition_accelerations():
    # a right-angle turn at 10 m/s with 1 s segments: |Δv| = 10·√2 over 1 s
    waypoints = np.array([[0, 0], [10, 0], [10, 10], [10, 20], [10, 30]], dtype=float)
    acc = model.transition_accelerations(waypoints, 0.5, 4.0, 2, 2)  # δ1 = δ2 = 1 s
    assert acc == pytest.approx([10 * math.sqrt(2), 0.0, 0.0])
    # a speed change at the phase switch: 10 m/s (δ1 = 1 s) to 5 m/s (δ2 = 2 s) over 1.5 s
    waypoints = np.array([[0, 0], [10, 0], [20, 0]], dtype=float)
    assert model.transition_accelerations(waypoints, 1 / 3, 3.0, 1, 1) == pytest.approx([5 / 1.5])
