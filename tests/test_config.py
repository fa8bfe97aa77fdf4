"""One TOML format for every process: defaults are the paper's, bad input is a clear error."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from quadlink.common.schema import ConfigError
from quadlink.config import Config, config_from_dict, config_to_toml, load_config

ROOT = Path(__file__).resolve().parents[1]


def test_config_file_holds_exactly_the_defaults():
    assert load_config(ROOT / "config" / "paper.toml") == Config()
    # Every key with its documentation, as config_to_toml writes it: a new key is in it too.
    assert (ROOT / "config" / "paper.toml").read_text() == config_to_toml(Config())


def test_defaults_are_the_papers_tables():
    c = Config()
    assert (c.plant.m, c.plant.Ix, c.plant.Iz, c.plant.Jr, c.plant.l) == (
        0.468,
        4.856e-3,
        8.801e-3,
        3.357e-5,
        0.225,
    )
    g = c.gains
    assert (g.lambda1, g.lambda2, g.lambda3, g.M1, g.M2, g.M3, g.gamma) == (1, 1, 1, 3, 1, 4, 1)
    assert c.disturbance.table3_d == (2.0, 0.8, 3.0)
    assert (c.disturbance.t_on, c.disturbance.t_off) == (5.0, 10.0)


def test_toml_round_trip():
    assert config_from_dict(tomllib.loads(config_to_toml(Config()))) == Config()


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ({"plant": {"Ixx": 1.0}}, "[plant] unknown key(s) 'Ixx'"),
        ({"plant": {"m": float("nan")}}, "plant.m = nan: must be a finite number"),
        ({"plant": {"m": -1.0}}, "plant.m = -1.0 kg: must be > 0.0"),
        ({"plant": {"m": "heavy"}}, "plant.m = 'heavy': must be a number"),
        ({"gains": {"switching": "tanh"}}, "gains.switching = 'tanh': must be one of"),
        ({"rotor": {"omega_min": 2000.0}}, "rotor.omega_min = 2000.0 rad/s: must be below"),
        ({"sim": {"control_rate_hz": 300.0}}, "whole number"),
        ({"disturbance": {"table3_d": [1.0, 2.0]}}, "must be a list of 3 numbers"),
        ({"disturbance": {"seed": 1.5}}, "disturbance.seed = 1.5: must be an integer"),
        ({"scenario": {"helix": {}}}, "[scenario] unknown table(s) 'helix'"),
        ({"plants": {}}, "unknown table(s) 'plants'"),
        ({"controller_model": {"m": 0.0}}, "controller_model.m = 0.0 kg: must be > 0.0"),
    ],
)
def test_bad_values_name_their_key(doc, message):
    with pytest.raises(ConfigError) as e:
        config_from_dict(doc)
    assert message in str(e.value)


def test_bad_files_are_clear_errors(tmp_path):
    with pytest.raises(ConfigError, match="cannot read config file"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant\nm = 1")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)


def test_controller_model_overrides_only_what_it_names():
    c = config_from_dict({"controller_model": {"m": 0.5}})
    assert c.nominal.m == 0.5 and c.nominal.Ix == c.plant.Ix and c.plant.m == 0.468
