"""The config schema, printed and reused: `bellshadow config --defaults / --json-schema`,
the committed JSON Schema, check_value, and the station ranges shared with stations.py."""

import dataclasses
import json
import os
import re
import subprocess
import sys

import pytest
from conftest import REPO  # noqa: E402

from bellshadow_ros.core.config import Config, ConfigError, Station, check_value, load_config
from bellshadow_ros.core.earth.stations import GroundStation, StationError, station_from_dict

SCHEMA_FILE = os.path.join(REPO, "config", "bellshadow.schema.json")


def bellshadow(*args) -> str:
    proc = subprocess.run([sys.executable, "-m", "bellshadow_ros.cli", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


@pytest.fixture(scope="module")
def defaults_text():
    return bellshadow("config", "--defaults")


@pytest.fixture(scope="module")
def schema_text():
    return bellshadow("config", "--json-schema")


def without_path(cfg):
    return {k: v for k, v in cfg.items() if k != "_path"}


def test_defaults_load_back_to_the_defaults(tmp_path, defaults_text):
    (tmp_path / "defaults.yaml").write_text(defaults_text)
    (tmp_path / "minimal.yaml").write_text("{}\n")
    printed = load_config(str(tmp_path / "defaults.yaml"))
    minimal = load_config(str(tmp_path / "minimal.yaml"))
    assert without_path(printed) == without_path(minimal)
    assert printed["bell"]["t_acq_s"] == 1e-3 and printed["recorder"]["mode"] == "auto"


def test_defaults_comment_every_key(defaults_text):
    lines = defaults_text.splitlines()
    keys = []
    for i, line in enumerate(lines):
        m = re.match(r"^(\s*)([a-z_]+):", line)
        if m:
            keys.append(m.group(2))
            assert lines[i - 1].strip().startswith("#"), f"no comment above {line!r}"
    assert set(Config.model_fields) <= set(keys)
    assert "# acquisition window of one run [s]; number in 1e-06..10" in defaults_text
    assert "one of physical, paper" in defaults_text
    # The list sections are commented examples: uncommented, they are a valid station.
    assert "#   latitude_deg: 40.7128" in defaults_text


def test_json_schema_is_valid_and_committed(schema_text):
    schema = json.loads(schema_text)
    assert schema["type"] == "object" and schema["additionalProperties"] is False
    assert set(schema["properties"]) == set(Config.model_fields)
    station = schema["$defs"]["Station"]
    assert station["required"] == ["id", "latitude_deg", "longitude_deg"]
    assert station["properties"]["latitude_deg"]["maximum"] == 90.0
    with open(SCHEMA_FILE, encoding="utf-8") as f:
        committed = f.read()
    assert committed == schema_text, ("config/bellshadow.schema.json is stale: run `bellshadow "
                                      "config --json-schema > config/bellshadow.schema.json`")


def test_default_yaml_names_the_schema():
    with open(os.path.join(REPO, "config", "default.yaml"), encoding="utf-8") as f:
        assert "# yaml-language-server: $schema=bellshadow.schema.json\n" in f.read()


@pytest.mark.parametrize("key, value, expected", [
    ("bell.t_acq_s", 0.01, 0.01),
    ("bell.t_acq_s", "1.0e-3", 1e-3),          # YAML 1.1 reads 1.0e-3 without sign as a string
    ("bell.n_runs", 30.0, 30),
    ("bell.accidental_model", "paper", "paper"),
    ("station_defaults.background_rate_hz", 0, 0.0),
    ("shadow.swap_probability", 1.0, 1.0),
    ("shadow.grid_step_deg", 0.05, 0.05),
    ("shadow.scenarios", ["swap", "qber"], ["swap", "qber"]),
])
def test_check_value_accepts(key, value, expected):
    out = check_value(key, value)
    assert out == expected and type(out) is type(expected)


@pytest.mark.parametrize("key, value, message", [
    ("bell.t_acq_s", -1.0, "t_acq_s: -1.0 is below the minimum 1e-06"),
    ("bell.n_runs", 1, "n_runs: 1 is below the minimum 2"),
    ("bell.n_runs", 2.5, "n_runs: expected a whole number, got 2.5"),
    ("bell.accidental_model", "ideal", "accidental_model: 'ideal' is not one of physical, paper"),
    ("station_defaults.background_rate_hz", -1.0,
     "background_rate_hz: -1.0 is below the minimum 0"),
    ("shadow.swap_probability", 1.5, "swap_probability: 1.5 is above the maximum 1"),
    ("shadow.grid_step_deg", float("nan"), "grid_step_deg: nan is not a finite number"),
    ("shadow.scenarios", ["swap", "x"], "scenarios[1]: 'x' is not one of"),
    ("links.space_links", 1, "space_links: expected true or false, got 1"),
])
def test_check_value_refuses_naming_the_key(key, value, message):
    with pytest.raises(ConfigError) as err:
        check_value(key, value)
    assert str(err.value).startswith(message)
    assert isinstance(err.value, ValueError)


def test_check_value_unknown_key():
    with pytest.raises(KeyError, match="bell.t_acq"):
        check_value("bell.t_acq", 1.0)


@pytest.mark.parametrize("text, message", [
    ("links: {space_links: 1}\n", "links.space_links: expected true or false, got 1"),
    ("bell: {n_runs: 2.5}\n", "bell.n_runs: expected a whole number, got 2.5"),
    ("seed: yes\n", "seed: expected a number, got True"),
    ("shadow: {scenarios: [swap, nope]}\n", "shadow.scenarios[1]: 'nope' is not one of"),
    ("constellation: {synthetic: [{n_satellites: 2}]}\n",
     "constellation.synthetic[0].kind: required key is missing"),
    ("time: {time_scale: 1.0e9}\n", "time.time_scale: 1000000000.0 is above the maximum 100000"),
    ("time: {scale: 2}\n", "time.scale: unknown key (known: clock_rate_hz, duration_s, "
                           "start_utc, start_wait_s, time_scale)"),
    ("ground_stations_file: nowhere.yaml\n", "nowhere.yaml: cannot read"),
])
def test_config_errors_are_worded(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_config(str(path))
    assert message in str(err.value)


def test_yaml_11_number_strings_and_nulls_take_defaults(tmp_path):
    path = tmp_path / "ok.yaml"
    path.write_text("hardware: {source_rate_hz: 1.0e7, eta_zenith: null}\ntime:\n"
                    "constellation: {tle_files: [a.tle]}\n")
    cfg = load_config(str(path))
    assert cfg["hardware"]["source_rate_hz"] == 1e7 and cfg["hardware"]["eta_zenith"] == 0.5
    assert cfg["time"]["time_scale"] == 1.0
    assert cfg["constellation"]["tle_files"] == [str(tmp_path / "a.tle")]


def test_station_ranges_and_defaults_come_from_the_schema():
    for name in ("latitude_deg", "telescope_radius_m", "elevation_mask_deg"):
        field = Station.model_fields[name]
        lo = next(m.ge for m in field.metadata if hasattr(m, "ge"))
        with pytest.raises(StationError) as err:
            station_from_dict({"id": "a", "latitude_deg": 0.0, "longitude_deg": 0.0,
                               name: lo - 1.0})
        assert err.value.field == name and "is outside" in err.value.reason
    with pytest.raises(StationError, match="latitude_deg: 95.0 is outside -90..90"):
        station_from_dict({"id": "a", "latitude_deg": 95.0, "longitude_deg": 0.0})
    with pytest.raises(StationError, match="height_m: nan is not a finite number"):
        station_from_dict({"id": "a", "latitude_deg": 1.0, "longitude_deg": 0.0,
                           "height_m": float("nan")})
    # GroundStation keeps its own defaults (a dataclass): they must agree with the schema's.
    for f in dataclasses.fields(GroundStation):
        if f.name in Station.model_fields and f.default is not dataclasses.MISSING \
                and Station.model_fields[f.name].default is not None:
            assert Station.model_fields[f.name].default == f.default, f.name
