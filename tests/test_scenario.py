"""Scenario defaults, loading, overrides and every kind of bad input."""

import math

import pytest

from planner.model import scenario_covert_ratio

from planner.scenario import (DEFAULT, SCENARIO_KEYS, Scenario, ScenarioError, build_scenario,
                              parse_override, scenario_from_mapping)


def test_defaults_are_model_md_table():
    sc = DEFAULT
    assert (sc.q_I, sc.q_F, sc.q_S, sc.q_D) == ((0, 350), (700, 350), (200, 500), (500, 200))
    assert (sc.q_W, sc.q_E, sc.r_W, sc.r_E, sc.H) == ((350, 450), (350, 200), 15, 15, 75)
    assert (sc.sigma2, sc.beta0, sc.psi, sc.B, sc.T, sc.eta) == (1e-12, 1e-3, 1e-13, 1e6, 100, 2.1)
    assert (sc.N1, sc.N2, sc.eps, sc.xi, sc.V_max) == (50, 50, 0.01, 0.01, 50)
    assert (sc.jam_in_rate, sc.energy_model) == ("peak", "paper")
    assert set(SCENARIO_KEYS) == set(
        "q_I q_F q_S q_D q_W q_E r_W r_E H sigma2 P_S_max P_R_max P_J_max V_max a_max N1 N2 beta0 eta eps "
        "xi B psi T jam_in_rate energy_model P0 P1 U_tip v0 d0 rho s A "
        "covert_margin covert_criterion outage_max r_R wind".split())
    assert (sc.r_R, sc.wind) == (0, (0, 0))
    assert (sc.covert_margin, sc.covert_criterion, sc.outage_max, scenario_covert_ratio(sc)) == (0, "mean", None, 0.01)


def test_acceleration_limit_can_be_lifted():
    assert DEFAULT.a_max == 5.0
    assert build_scenario(overrides=["a_max=none"]).a_max is None
    assert scenario_from_mapping({"a_max": math.inf}).a_max is None
    assert build_scenario(overrides=["a_max=8"]).a_max == 8
    with pytest.raises(ScenarioError, match="key 'a_max': must be > 0"):
        scenario_from_mapping({"a_max": 0})


def test_frozen_and_hashable():
    with pytest.raises(Exception):
        DEFAULT.eps = 0.5
    assert hash(DEFAULT) == hash(Scenario())


def test_overrides_and_toml(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('eps = 0.005\nq_W = [340, 440]\nenergy_model = "exact"\nsigma2_dB = -110\n')
    sc = build_scenario(path, ["T=80", "q_E=360,210"])
    assert sc.eps == 0.005 and sc.q_W == (340, 440) and sc.energy_model == "exact"
    assert sc.sigma2 == pytest.approx(1e-11)
    assert sc.T == 80 and sc.q_E == (360, 210)
    assert parse_override("N1=20") == ("N1", 20)
    assert parse_override("q_W=350,450") == ("q_W", (350, 450))
    # a [scenario] table is accepted as the only table
    path.write_text("[scenario]\neps = 0.02\n")
    assert build_scenario(path).eps == 0.02


BAD = [
    ({"bogus": 1}, "key 'bogus': unknown key"),
    ({"eps": "small"}, "key 'eps'"),
    ({"N1": 2.5}, "key 'N1'"),
    ({"T": math.nan}, "key 'T': must be a finite number"),
    ({"P_S_max": 0}, "key 'P_S_max': must be > 0"),
    ({"P_J_max": -1}, "key 'P_J_max': must be > 0"),
    ({"sigma2": 0.0}, "key 'sigma2': must be > 0"),
    ({"eps": 1.0}, "key 'eps': must lie in (0, 1)"),
    ({"eps": 0.0}, "key 'eps': must lie in (0, 1)"),
    ({"N1": 0}, "key 'N1': must be >= 1"),
    ({"N2": -3}, "key 'N2': must be >= 1"),
    ({"r_W": 200.0}, "r_W: warden error radius"),
    ({"T": 10.0}, "T: the flight q_I -> q_F"),
    ({"q_W": (1, 2, 3)}, "key 'q_W'"),
    ({"energy_model": "magic"}, "key 'energy_model'"),
    ({"r_E": -1}, "key 'r_E': must be >= 0"),
    ({"N1": True}, "key 'N1': booleans are not accepted"),
]


@pytest.mark.parametrize("values, message", BAD)
def test_bad_input_gives_one_clear_line(values, message):
    with pytest.raises(ScenarioError) as err:
        scenario_from_mapping(values)
    text = str(err.value)
    assert message in text
    assert "\n" not in text


def test_bad_files_and_overrides(tmp_path):
    with pytest.raises(ScenarioError, match="no such scenario file"):
        build_scenario(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("eps = = 1\n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        build_scenario(bad)
    with pytest.raises(ScenarioError, match="expected key=value"):
        build_scenario(overrides=["eps"])
    with pytest.raises(ScenarioError, match="key 'sigma2_dB'"):
        build_scenario(overrides=["sigma2_dB=loud"])
    with pytest.raises(ScenarioError, match="both given"):
        scenario_from_mapping({"sigma2": 1e-12, "sigma2_dB": -120})


def test_replace_validates():
    assert DEFAULT.replace(T=50).T == 50
    with pytest.raises(ScenarioError):
        DEFAULT.replace(T=1.0)
