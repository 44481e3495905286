"""Campaign files: parsing, enumeration and one-line errors for bad files."""

from __future__ import annotations

import subprocess

import pytest

from verify.campaign.model import CampaignError
from verify.campaign.parsing import load_campaign, parse_campaign
from verify.runs.steps import check_step_settings

from verify_fixtures import PYTHON, REPO, TINY_CAMPAIGN, run_cli, write_campaign

BAD_FILES = [
    ('schemes = ["prop", "foo"]', "unknown scheme 'foo'"),
    ("bogus = 1", "unknown key 'bogus'"),
    ("[scenario]\neps = 2", "key 'eps': must lie in (0, 1)"),
    ("[scenario]\nr_W = 500", "r_W: warden error radius 500 m"),
    ("[sweep.grid]\nepsx = [1]", "unknown scenario key 'epsx'"),
    ("[sweep.grid]\neps = []", "eps: the list of values is empty"),
    ('[sweep.grid]\neps = [0.01, "a"]', "key 'eps'"),
    ("[sweep.grid]\neps = [0.01, 0.01]", "a value is listed twice"),
    ("[sweep.grid]\nT = [-5]", "key 'T': must be > 0"),
    ("[sweep.zip]\nr_W = [1, 2]\nr_E = [1]", "zipped lists must have equal lengths"),
    ("[sweep.grid]\neps = [0.01]\n[sweep.zip]\neps = [0.02]", "in both grid and zip"),
    ("[sweep]\ncartesian = {eps = [0.1]}", "unknown key 'cartesian'"),
    ("seeds = [1, 1]", "seeds: a seed is listed twice"),
    ('seeds = ["a"]', "seeds: expected integers"),
    ('[planner]\npower_method = "x"', "power_method: must be one of"),
    ("[planner]\nmax_iterations = 0", "max_iterations: must be >= 1"),
    ('schemes = ["prop"]\n[flight]\nschemes = ["ben1"]', "'ben1' is not among the campaign's schemes"),
    ("x = [", "not valid TOML"),
]


@pytest.mark.parametrize("text, expected", BAD_FILES)
def test_bad_campaign_file_gets_one_clear_line(tmp_path, text, expected):
    path = write_campaign(tmp_path, text)
    with pytest.raises(CampaignError) as err:
        load_campaign(path)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(str(path))
    assert expected in message


#: section: (setting, what the error names); the check and flight settings of a campaign are
#: checked before anything runs, in one line that speaks of the setting, not of pydantic.
BAD_SETTINGS = {
    "montecarlo": [('wardens = ["psychic"]', "[montecarlo] wardens"),
                   ('wardens = "paper"', "[montecarlo] wardens: Input should be a valid tuple"),
                   ("trials = -1", "[montecarlo] trials: must be >= 1"),
                   ("confidence = 1.5", "[montecarlo] confidence: must lie in (0, 1)"),
                   ("halfwidth = 0", "[montecarlo] halfwidth: must lie in [1e-06, 0.5)"),
                   ("foo = 1", "[montecarlo] unknown key 'foo'"),
                   ("trials = 10\nhalfwidth = 0.01", "give either trials or halfwidth"),
                   ("seed = 3", "top-level 'seeds' list")],
    "flight": [("speedup = -1", "[flight] speedup must be a finite number > 0"),
               ("tolerances = { bogus = 1 }", "[flight] tolerances:"),
               ('mode = "fly"', "[flight] mode must be one of"),
               ("warp = 9", "[flight] unknown key 'warp'")],
}


@pytest.mark.parametrize("section, table, expected",
                         [(section, *case) for section, cases in BAD_SETTINGS.items() for case in cases])
def test_check_and_flight_settings_are_validated_up_front(tmp_path, section, table, expected):
    with pytest.raises(CampaignError) as err:
        check_step_settings(load_campaign(write_campaign(tmp_path, f"[{section}]\n{table}\n")))
    message = str(err.value)
    assert expected in message and "\n" not in message
    assert "Value error" not in message


def test_bad_campaign_file_cli_exits_2_with_one_line(tmp_path):
    path = write_campaign(tmp_path, "[sweep.grid]\nepsx = [0.1]\n")
    out = tmp_path / "out"
    res = run_cli("campaign", str(path), "-o", str(out), "--no-progress", timeout=60)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error: ") and "epsx" in lines[0] and "Traceback" not in res.stderr
    assert not out.exists()  # nothing was created for a bad file
    missing = run_cli("campaign", str(tmp_path / "nope.toml"), timeout=60)
    assert missing.returncode == 2 and "no such campaign file" in missing.stderr


def test_grid_times_zip_times_schemes_times_seeds(tmp_path):
    text = """
schemes = ["ben2", "prop"]
seeds = [1, 2]
[sweep.grid]
eps = [0.005, 0.01, 0.02]
[sweep.zip]
r_W = [5, 10]
r_E = [6, 12]
"""
    campaign = load_campaign(write_campaign(tmp_path, text))
    runs = campaign.runs()
    assert len(runs) == 3 * 2 * 2 * 2
    assert len({r.run_id for r in runs}) == len(runs)
    points = {(r.point["eps"], r.point["r_W"], r.point["r_E"]) for r in runs}
    assert (0.01, 10, 12) in points and (0.01, 10, 6) not in points  # zipped, not crossed
    assert [r.index for r in runs] == list(range(len(runs)))
    # the run id is a config hash: same configuration -> same id, any change -> another id
    again = load_campaign(write_campaign(tmp_path, text, "again.toml")).runs()
    assert [r.run_id for r in again] == [r.run_id for r in runs]
    other = load_campaign(write_campaign(tmp_path, text.replace("seeds = [1, 2]", "seeds = [1, 3]"), "o.toml"))
    assert {r.run_id for r in other.runs()} != {r.run_id for r in runs}


def test_invalid_combination_is_a_run_not_a_file_error(tmp_path):
    # r_W = 500 m is a valid radius on its own but larger than |q_S - q_W|: that point must run
    # (and be recorded as failed), not reject the whole campaign.
    campaign = load_campaign(write_campaign(tmp_path, TINY_CAMPAIGN))
    assert len(campaign.runs()) == 4
    assert {r.point["r_W"] for r in campaign.runs()} == {15, 500}


def test_duplicate_configurations_are_rejected():
    # 100 and 100.0 are the same flight period: the run id hashes the resolved scenario
    with pytest.raises(CampaignError, match="same configuration"):
        parse_campaign({"sweep": {"grid": {"T": [100, 100.0]}}}, "dup.toml")


def test_embedded_default_campaign():
    campaign = load_campaign(None)
    assert campaign.schemes == ("prop", "ben1", "ben2")
    assert campaign.montecarlo["wardens"] == ["paper", "instantaneous"]
    assert campaign.flight_schemes == ()  # the paper's plans are not flown, the flight-ready ones are
    runs = campaign.runs()
    assert len(runs) == 7  # the three schemes, the certified and outage Prop variants, two flight-ready
    assert [r.flight is not None for r in runs] == [False] * 5 + [True, True]
    assert all(r.montecarlo is not None for r in runs)
    assert runs[0].scenario == {}  # the paper's default scenario
    assert [r.label.split()[0] for r in runs[3:]] == ["prop[certified]", "prop[outage]", "prop[flight-ready]",
                                                      "prop[flight-ready-wind]"]
    assert runs[3].certify == {"trials": 1_000_000, "confidence": 0.95, "looks": 1}
    assert runs[4].scenario == {"covert_criterion": "outage", "outage_max": 0.05}
    assert runs[5].scenario == {} and runs[5].certify == runs[3].certify
    assert (runs[5].flight_ready, runs[6].flight_ready) == ({"gust": 0.0}, {"gust": 3.0})
    assert runs[6].scenario == {"wind": [2.0, 6.0]} and runs[6].certify == runs[3].certify
    assert runs[5].flight == campaign.flight
    assert (runs[6].flight["wind_north_mps"], runs[6].flight["wind_east_mps"], runs[6].flight["gust_mps"]) == (6, 2, 3)


def test_flight_ready_variants_are_certified_and_bounded():
    base = {"schemes": ["ben2"], "montecarlo": {"trials": 1000}}
    campaign = parse_campaign({**base, "variants": [{"name": "v", "flight_ready": {"gust": 2.0}}]}, "c.toml")
    run = campaign.runs()[1]
    assert run.flight_ready == {"gust": 2.0} and run.certify["trials"] == 1000
    for bad, match in (({"gust": 9.0}, "measured for gusts up to 3"), ({"gust": "x"}, "must be a number"),
                       ({"wind": 1}, "unknown key"), ("yes", "true or a table")):
        with pytest.raises(CampaignError, match=match):
            parse_campaign({**base, "variants": [{"name": "v", "flight_ready": bad}]}, "c.toml")
    with pytest.raises(CampaignError, match="is certified"):
        parse_campaign({**base, "variants": [{"name": "v", "flight_ready": True, "certify": False}]}, "c.toml")


def test_variant_flights_need_a_flight_table_and_valid_settings():
    base = {"schemes": ["ben2"], "montecarlo": {"trials": 1000}}
    with pytest.raises(CampaignError, match="needs the campaign's \\[flight\\] table"):
        parse_campaign({**base, "variants": [{"name": "v", "flight": {}}]}, "c.toml")
    with pytest.raises(CampaignError, match="^c.toml: \\[\\[variants\\]\\] 'v' flight: speedup must be"):
        check_step_settings(parse_campaign({**base, "flight": {"schemes": []},
                                            "variants": [{"name": "v", "flight": {"speedup": -1}}]}, "c.toml"))
    with pytest.raises(CampaignError, match="'schemes' is not a flight setting here"):
        parse_campaign({**base, "flight": {"schemes": []},
                        "variants": [{"name": "v", "flight": {"schemes": ["ben2"]}}]}, "c.toml")
    campaign = parse_campaign({**base, "flight": {"schemes": [], "speedup": 5},
                               "variants": [{"name": "v", "flight": {"mode": "mission"}}]}, "c.toml")
    assert [r.flight for r in campaign.runs()] == [None, {"speedup": 5, "mode": "mission"}]
    with pytest.raises(CampaignError, match="'seed' is not a flight setting here"):
        parse_campaign({**base, "flight": {"schemes": []},
                        "variants": [{"name": "v", "flight": {"seed": 3}}]}, "c.toml")


def test_print_default_campaign_cli():
    res = run_cli("default-campaign", timeout=60)
    assert res.returncode == 0
    assert 'schemes = ["prop", "ben1", "ben2"]' in res.stdout


#: What reading a campaign file must not load: the check and flight code and the MAVLink stack.
RUN_ONLY_MODULES = ("linksim.flight", "linksim.montecarlo", "pymavlink", "mavsdk")


@pytest.mark.parametrize("also_import, expected", [
    ("", []),
    ("import linksim.montecarlo", ["linksim.montecarlo"]),  # negative control: the probe sees an import
    ("import linksim.flight", ["linksim.flight"]),
])
def test_reading_the_default_campaign_loads_no_check_or_flight_code(also_import, expected):
    probe = (f"import sys\nfrom verify.campaign.parsing import load_campaign\nload_campaign(None)\n{also_import}\n"
             f"print(' '.join(m for m in {RUN_ONLY_MODULES!r} if m in sys.modules))")
    result = subprocess.run([PYTHON, "-c", probe], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == expected
