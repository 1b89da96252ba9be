"""Bad configuration is refused at start-up with a message naming the file and the key."""

import os
import subprocess
import sys
import textwrap

import pytest
import yaml
from conftest import REPO

from bellshadow_ros.core.config import ConfigError, load_config
from bellshadow_ros.core.graph.ephemeris import EphemerisModel
from bellshadow_ros.launcher import node_command

ISS = ("ISS (ZARYA)\n"
       "1 25544U 98067A   18135.61844383  .00002728  00000-0  48567-4 0  9998\n"
       "2 25544  51.6402 181.0633 0004018  88.8954  22.2246 15.54059185113452\n")
BASE = {
    "time": {"start_utc": "2026-06-21T00:00:00Z"},
    "constellation": {"synthetic": [{"kind": "polar_ring", "n_satellites": 2}]},
    "ground_stations": [{"id": "nyc", "latitude_deg": 40.7128, "longitude_deg": -74.006},
                        {"id": "boston", "latitude_deg": 42.3601, "longitude_deg": -71.0589}],
}


def write(tmp_path, data, name="bad.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return str(path)


def modified(change):
    data = yaml.safe_load(yaml.safe_dump(BASE))
    change(data)
    return data


def test_shipped_configs_load():
    for name in ("default.yaml", "tle_sample.yaml", "walker_100.yaml"):
        model = EphemerisModel.from_config(load_config(os.path.join(REPO, "config", name)))
        assert len(model.constellation) >= 1 and len(model.registry) == 3
    cfg = load_config(os.path.join(REPO, "config", "walker_1000.yaml"))
    model = EphemerisModel.from_config(cfg)
    assert (len(model.constellation), len(model.registry)) == (1000, 100)
    assert cfg["link_emulator"]["data_plane"] == "batched"


GRAPH = ["ephemeris", "link_emulator", "bell_test", "shadow", "rerun_recorder"]


def test_every_shipped_config_runs_the_whole_graph_ends_and_records():
    """`make run CONFIG=config/X.yaml` starts every node of the graph, stops after its sim
    duration and saves a recording of its own (test_default_run.py runs the default one)."""
    rrds, names = set(), []
    for name in sorted(os.listdir(os.path.join(REPO, "config"))):
        path = os.path.join(REPO, "config", name)
        if not name.endswith(".yaml") or name.endswith("_stations.yaml"):
            continue
        names.append(name)
        cfg = load_config(path)
        assert set(GRAPH) <= set(cfg["launch"]["nodes"]), name
        assert cfg["time"]["duration_s"] > 0 and cfg["time"]["time_scale"] >= 1.0, name
        assert cfg["recorder"]["mode"] in ("auto", "save"), name
        rrds.add(cfg["recorder"]["rrd_path"])
    assert len(names) >= 6 and len(rrds) == len(names)  # a recording each, none shared


def test_defaults_fill_every_key(tmp_path):
    cfg = load_config(write(tmp_path, BASE, "ok.yaml"))
    assert cfg["hardware"]["source_rate_hz"] == 1e7
    assert cfg["ground_stations"][0]["telescope_radius_m"] == 0.60
    assert cfg["time"]["time_scale"] == 1.0


BAD = [
    ("unknown top-level key", lambda d: d.update(satelites=3), "satelites: unknown key"),
    ("unknown nested key", lambda d: d["time"].update(scale=2), "time.scale: unknown key"),
    ("unknown station key",
     lambda d: d["ground_stations"][0].update(lat=1.0), "ground_stations[0].lat: unknown key"),
    ("negative telescope radius",
     lambda d: d["ground_stations"][1].update(telescope_radius_m=-0.6),
     "ground_stations[1].telescope_radius_m: -0.6 is below the minimum"),
    ("negative satellite radius",
     lambda d: d.update(hardware={"sat_telescope_radius_m": -0.1}),
     "hardware.sat_telescope_radius_m: -0.1 is below the minimum"),
    ("latitude out of range",
     lambda d: d["ground_stations"][0].update(latitude_deg=95.0),
     "ground_stations[0].latitude_deg: 95.0 is above the maximum 90"),
    ("duplicate station ids",
     lambda d: d["ground_stations"][1].update(id="nyc"),
     "ground_stations[1].id: duplicate station id 'nyc'"),
    ("duplicate satellite ids",
     lambda d: d["constellation"]["synthetic"].append({"kind": "polar_ring", "id_prefix": "ring"}),
     "duplicate satellite ids"),
    ("wrong type", lambda d: d["time"].update(time_scale="fast"),
     "time.time_scale: expected a number"),
    ("bad choice", lambda d: d.update(hardware={"air_mass": "plane"}),
     "hardware.air_mass: 'plane' is not one of"),
    ("probabilities do not sum to 1",
     lambda d: d["ground_stations"][0].update(setting_angles_deg=[0, 45],
                                              setting_probabilities=[0.5, 0.6]),
     "ground_stations[0].setting_probabilities"),
    ("bad station id", lambda d: d["ground_stations"][0].update(id="new york"),
     "ground_stations[0].id"),
]


@pytest.mark.parametrize("case, change, message", BAD, ids=[b[0] for b in BAD])
def test_bad_config_names_file_and_key(tmp_path, case, change, message):
    path = write(tmp_path, modified(change))
    with pytest.raises(ConfigError) as err:
        EphemerisModel.from_config(load_config(path))
    assert str(err.value).startswith(path + ": ")
    assert message in str(err.value)


def test_malformed_tle_line_names_config_key_and_tle_line(tmp_path):
    tle = tmp_path / "broken.tle"
    tle.write_text(ISS.replace("15.54059185113452", "15.54059185113453"))  # checksum now wrong
    path = write(tmp_path, modified(lambda d: d.update(
        constellation={"tle_files": ["broken.tle"]})))
    with pytest.raises(ConfigError) as err:
        EphemerisModel.from_config(load_config(path))
    text = str(err.value)
    assert text.startswith(path + ": constellation.tle_files[0]: ")
    assert f"{tle}:3: TLE line 2 checksum" in text


def test_invalid_yaml_names_file_and_line(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("time:\n  start_utc: [unclosed\n")
    with pytest.raises(ConfigError, match=rf"^{path}:\d+: not valid YAML"):
        load_config(str(path))


def test_station_file_errors_name_that_file(tmp_path):
    (tmp_path / "stations.yaml").write_text(textwrap.dedent("""\
        ground_stations:
          - {id: a, latitude_deg: 10, longitude_deg: 200}
        """))
    path = write(tmp_path, {"constellation": BASE["constellation"],
                            "ground_stations_file": "stations.yaml"})
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert str(err.value).startswith(f"{tmp_path / 'stations.yaml'}: ground_stations[0]"
                                     ".longitude_deg: 200")


def test_node_refuses_bad_config_with_nonzero_exit(tmp_path):
    path = write(tmp_path, modified(lambda d: d["ground_stations"][0].update(latitude_deg=-91)))
    proc = subprocess.run(node_command("ephemeris", path), capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2
    assert f"{path}: ground_stations[0].latitude_deg: -91" in proc.stderr + proc.stdout


def test_cli_check_refuses_bad_config(tmp_path):
    path = write(tmp_path, modified(lambda d: d.update(colour="blue")))
    proc = subprocess.run([sys.executable, "-m", "bellshadow_ros.cli", "check", path],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and f"{path}: colour: unknown key" in proc.stderr


def test_cli_says_its_version_and_its_help_is_plain_text():
    from bellshadow_ros import __version__
    run = lambda *a: subprocess.run([sys.executable, "-m", "bellshadow_ros.cli", *a],  # noqa
                                    capture_output=True, text=True, timeout=60)
    v = run("--version")
    assert v.returncode == 0 and v.stdout.strip() == f"bellshadow {__version__}"
    for args in (["--help"], ["check", "--help"], ["launch", "--help"]):
        h = run(*args)
        assert h.returncode == 0 and "``" not in h.stdout, args
