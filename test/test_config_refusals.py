"""Configurations `bellshadow check` used to accept and a node then broke on: each is refused
with exit code 2 and one line naming the file and the key, by `bellshadow check`, by
`bellshadow launch` and by the node itself (real processes, as a user starts them)."""

import os
import socket
import subprocess
import sys

import pytest
import yaml

from bellshadow_ros.core.config import ConfigError, check_recording, check_value, load_config
from bellshadow_ros.launcher import node_command

BASE = {
    "time": {"start_utc": "2026-06-21T00:00:00Z", "duration_s": 5.0, "time_scale": 10.0},
    "constellation": {"synthetic": [{"kind": "polar_ring", "n_satellites": 1}]},
    "launch": {"nodes": ["ephemeris", "rerun_recorder"]},
}


def write(tmp_path, recorder, name="graph.yaml"):
    path = tmp_path / name
    rec = {"mode": "save", "rrd_path": str(tmp_path / "out" / "run.rrd"), **recorder}
    path.write_text(yaml.safe_dump(dict(BASE, recorder=rec)))
    return str(path)


def run(cmd, tmp_path, timeout=120):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=tmp_path)


def cli(*args):
    return [sys.executable, "-m", "bellshadow_ros.cli", *args]


def one_line(text: str, needle: str) -> str:
    """The one line of ``text`` holding ``needle``; no traceback anywhere."""
    assert "Traceback" not in text, text
    lines = [line for line in text.splitlines() if needle in line]
    assert len(lines) == 1, text
    return lines[0]


def assert_refused_everywhere(tmp_path, path, key, reason):
    """`bellshadow check`, `bellshadow launch` and the recorder node: exit 2, one line."""
    check = run(cli("check", path), tmp_path)
    assert check.returncode == 2, check.stdout + check.stderr
    assert check.stderr.strip() == f"bellshadow: {path}: {key}: {reason}", check.stderr
    launch = run(cli("launch", path), tmp_path)
    assert launch.returncode == 2, launch.stdout + launch.stderr
    assert one_line(launch.stdout + launch.stderr, f"{path}: {key}: ") \
        == f"bellshadow: {path}: {key}: {reason}"
    assert "started" not in launch.stdout, launch.stdout     # refused before any node
    node = run(node_command("rerun_recorder", path), tmp_path, timeout=60)
    assert node.returncode == 2, node.stdout + node.stderr
    assert one_line(node.stdout + node.stderr, f"{path}: {key}: ").endswith(
        f"configuration refused: {path}: {key}: {reason}")


# --------------------------------------------------------------- recorder.server_memory_limit

@pytest.mark.parametrize("value, reason", [
    ("lots", "'lots' is not a memory size: a number and a unit, B, kB, MB, GB, TB, KiB, MiB, "
             "GiB, TiB (as written) or %, e.g. 64MiB, 1GiB, 10%"),
    ("-5MiB", "'-5MiB' is below the minimum 1MiB"),
    ("0", "'0' has no unit: give one of B, kB, MB, GB, TB, KiB, MiB, GiB, TiB (as written) "
          "or %, e.g. 64MiB, 1GiB, 10%"),
    ("99999999TiB", "'99999999TiB' is above the maximum 1TiB"),
    ("64mb", "'64mb' has the unit 'mb': give one of B, kB, MB, GB, TB, KiB, MiB, GiB, TiB "
             "(as written) or %, e.g. 64MiB, 1GiB, 10%"),
    ("150%", "'150%' is above the maximum 100%"),
])
def test_a_bad_server_memory_limit_is_refused(tmp_path, value, reason):
    path = write(tmp_path, {"server_memory_limit": value})
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert str(err.value) == f"{path}: recorder.server_memory_limit: {reason}"
    with pytest.raises(ConfigError, match=r"^server_memory_limit: "):
        check_value("recorder.server_memory_limit", value)   # a -p override, as the node does


def test_a_bad_server_memory_limit_stops_check_launch_and_the_serving_node(tmp_path):
    """The case of the issue: serve mode, 'lots' (the node died in rerun, RuntimeError, the
    launcher restarted it four times and ended with code 0)."""
    path = write(tmp_path, {"mode": "serve", "server_memory_limit": "lots"})
    assert_refused_everywhere(tmp_path, path, "recorder.server_memory_limit",
                              "'lots' is not a memory size: a number and a unit, B, kB, MB, GB, "
                              "TB, KiB, MiB, GiB, TiB (as written) or %, e.g. 64MiB, 1GiB, 10%")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("value", ["64MiB", "64 MiB", "1.5GiB", "1MiB", "1TiB", "500MB",
                                   "25%", "100%"])
def test_every_accepted_server_memory_limit_is_one_rerun_takes(value):
    """What the schema accepts, rerun's gRPC server takes as it is handed over (it refuses
    with RuntimeError what it cannot read)."""
    import rerun as rr
    given = check_value("recorder.server_memory_limit", value)
    assert given == value.replace(" ", "")
    rec = rr.RecordingStream("bellshadow-test")
    try:
        rec.set_sinks(rr.GrpcServerSink(bind_ip="127.0.0.1", port=_free_port(),
                                        server_memory_limit=given))
    finally:
        rec.disconnect()


# --------------------------------------------------------------------- recorder.rrd_part_s

@pytest.mark.parametrize("value", [1e-9, 0.5, 9.99])
def test_an_rrd_part_shorter_than_the_minimum_is_refused(tmp_path, value):
    path = write(tmp_path, {"rrd_part_s": value})
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert str(err.value) == (f"{path}: recorder.rrd_part_s: {value:g} is below the minimum "
                              "10 (0: one file)")
    with pytest.raises(ConfigError, match=r"^rrd_part_s: .* is below the minimum 10"):
        check_value("recorder.rrd_part_s", value)


@pytest.mark.parametrize("value", [0, 10, 120.0, 1e7])
def test_one_file_and_sane_parts_are_accepted(tmp_path, value):
    assert load_config(write(tmp_path, {"rrd_part_s": value}))["recorder"]["rrd_part_s"] == value


def test_an_rrd_part_of_a_nanosecond_stops_check_launch_and_the_node(tmp_path):
    path = write(tmp_path, {"rrd_part_s": 1e-9})
    assert_refused_everywhere(tmp_path, path, "recorder.rrd_part_s",
                              "1e-09 is below the minimum 10 (0: one file)")


# ----------------------------------------------------------------------- recorder.bag_path

BAG_REASON = ("{bag!r} exists already (a directory): a bag is written anew, never appended "
              "to; remove it or name a new one")


def test_an_existing_bag_is_refused_by_check_launch_and_the_node(tmp_path, monkeypatch):
    """Loading the file does not look (a replay reads that very bag with the recording's
    config); starting a recording does: nothing is written, nothing is recorded elsewhere."""
    monkeypatch.chdir(tmp_path)      # bag_path is relative to the working directory
    bag = tmp_path / "run_bag"
    bag.mkdir()
    path = write(tmp_path, {"bag_path": "run_bag"})
    assert load_config(path)["recorder"]["bag_path"] == "run_bag"
    with pytest.raises(ConfigError) as err:
        check_recording(load_config(path))
    assert str(err.value) == f"{path}: recorder.bag_path: {BAG_REASON.format(bag='run_bag')}"
    assert_refused_everywhere(tmp_path, path, "recorder.bag_path",
                              BAG_REASON.format(bag="run_bag"))
    assert sorted(os.listdir(tmp_path)) == ["graph.yaml", "run_bag"]   # no .rrd, no run_bag.1
    assert os.listdir(bag) == []


def test_the_launcher_does_not_restart_a_recorder_that_refuses_its_bag(tmp_path):
    """The launcher's own API (no check before the nodes): the recorder exits with code 2,
    the graph stops with code 2, the recorder is not started again on <bag_path>.1."""
    (tmp_path / "run_bag").mkdir()
    path = write(tmp_path, {"bag_path": "run_bag"})
    code = ("import sys; from bellshadow_ros.launcher import launch; "
            f"sys.exit(launch({path!r}, ['rerun_recorder']))")
    proc = run([sys.executable, "-c", code], tmp_path)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 2, out
    assert out.count("started rerun_recorder") == 1 and "restarted" not in out, out
    one_line(out, f"{path}: recorder.bag_path: ")
    assert not (tmp_path / "run_bag.1").exists()


def test_a_bag_that_does_not_exist_yet_is_accepted(tmp_path):
    path = write(tmp_path, {"bag_path": str(tmp_path / "new_bag")})
    check_recording(load_config(path))
    check = run(cli("check", path), tmp_path)
    assert check.returncode == 0, check.stderr


# ------------------------------------------------------------------------- duplicate keys

def test_a_key_given_twice_is_refused_naming_both_lines(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text("constellation:\n"
                    "  synthetic: [{kind: polar_ring, n_satellites: 1}]\n"
                    "ephemeris:\n"
                    "  rate_hz: 2.0\n"
                    "bell: {n_runs: 30}\n"
                    "ephemeris:\n"
                    "  rate_hz: 3.0\n")
    with pytest.raises(ConfigError) as err:
        load_config(str(path))
    assert str(err.value) == (f"{path}:6: ephemeris: duplicate key (first at {path}:3; YAML "
                              "would keep the last silently)")
    check = run(cli("check", str(path)), tmp_path)
    assert check.returncode == 2
    assert check.stderr == f"bellshadow: {err.value}\n"


@pytest.mark.parametrize("text, line, key, first", [
    ("bell: {n_runs: 30, t_acq_s: 1e-3, n_runs: 31}\n", 1, "bell.n_runs", 1),
    ("bell:\n  n_runs: 30\n  'n_runs': 31\n", 3, "bell.n_runs", 2),
    ("ground_stations:\n  - id: a\n    latitude_deg: 1\n    longitude_deg: 2\n"
     "    latitude_deg: 5\n", 5, "ground_stations[0].latitude_deg", 3),
    ("constellation:\n  synthetic:\n    - {kind: polar_ring}\n    - kind: walker_delta\n"
     "      total: 4\n      planes: 2\n      total: 6\n", 7, "constellation.synthetic[1].total",
     5),
])
def test_a_duplicate_key_anywhere_names_its_dotted_key(tmp_path, text, line, key, first):
    path = tmp_path / "dup.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_config(str(path))
    assert str(err.value) == (f"{path}:{line}: {key}: duplicate key (first at {path}:{first}; "
                              "YAML would keep the last silently)")


def test_a_duplicate_key_in_the_station_file_names_that_file(tmp_path):
    stations = tmp_path / "stations.yaml"
    stations.write_text("ground_stations:\n"
                        "  - {id: nyc, latitude_deg: 40.7, longitude_deg: -74.0}\n"
                        "  - id: boston\n"
                        "    latitude_deg: 42.4\n"
                        "    longitude_deg: -71.1\n"
                        "    id: bos\n")
    path = tmp_path / "c.yaml"
    path.write_text("constellation: {synthetic: [{kind: polar_ring}]}\n"
                    "ground_stations_file: stations.yaml\n")
    with pytest.raises(ConfigError) as err:
        load_config(str(path))
    assert str(err.value) == (f"{stations}:6: ground_stations[1].id: duplicate key (first at "
                              f"{stations}:3; YAML would keep the last silently)")


def test_the_same_key_in_different_mappings_is_no_duplicate(tmp_path):
    path = tmp_path / "ok.yaml"
    path.write_text("constellation: {synthetic: [{kind: polar_ring, n_satellites: 2}]}\n"
                    "ground_stations:\n"
                    "  - {id: a, latitude_deg: 1, longitude_deg: 2}\n"
                    "  - {id: b, latitude_deg: 1, longitude_deg: 3}\n"
                    "link_emulator: {swap_probability: 0.5}\n"
                    "shadow: {swap_probability: 0.6}\n")
    cfg = load_config(str(path))
    assert (cfg["link_emulator"]["swap_probability"], cfg["shadow"]["swap_probability"]) \
        == (0.5, 0.6)
