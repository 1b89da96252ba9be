"""No configuration or TLE file can hurt `load_config`, `load_tle_file` or `bellshadow check`:
each hostile input found by probing is refused at once with one short line naming the file
and the key (and configs that used to pass `check` and then crash the nodes are refused too)."""

import os
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from conftest import REPO

from bellshadow_ros import cli
from bellshadow_ros.core.config import ConfigError, load_config
from bellshadow_ros.core.earth.orbits import OrbitError, load_tle_file
from bellshadow_ros.core.graph.ephemeris import EphemerisModel
from bellshadow_ros.launcher import NODES, node_command

MAX_CONFIG_BYTES = 1024 * 1024        # core/config/limits.py
MAX_TLE_FILE_BYTES = 16 * 1024 * 1024  # core/earth/orbits.py

ISS = ("ISS (ZARYA)\n"
       "1 25544U 98067A   18135.61844383  .00002728  00000-0  48567-4 0  9998\n"
       "2 25544  51.6402 181.0633 0004018  88.8954  22.2246 15.54059185113452\n")
STATIONS = [{"id": "nyc", "latitude_deg": 40.7128, "longitude_deg": -74.006},
            {"id": "boston", "latitude_deg": 42.3601, "longitude_deg": -71.0589}]
RING = {"synthetic": [{"kind": "polar_ring", "n_satellites": 2}]}


def write_text(tmp_path, text, name="bad.yaml") -> str:
    path = tmp_path / name
    path.write_bytes(text) if isinstance(text, bytes) else path.write_text(text)
    return str(path)


def write_cfg(tmp_path, name="bad.yaml", **sections) -> str:
    data = {"constellation": RING, "ground_stations": STATIONS, **sections}
    return write_text(tmp_path, yaml.safe_dump(data), name)


def refused(path) -> str:
    with pytest.raises(ConfigError) as err:
        load_config(path)
    text = str(err.value)
    assert text.startswith(f"{path}:"), text
    assert "\n" not in text and len(text) <= len(path) + 300, text
    return text


def check_cli(path, capsys) -> str:
    """`bellshadow check` in this process: exit code 2, one line on stderr, nothing else."""
    code = cli.main(["check", path])
    out, err = capsys.readouterr()
    assert code == 2 and out == "", (code, out, err)
    assert err.count("\n") == 1 and err.startswith(f"bellshadow: {path}: "), err
    return err


def alias_bomb() -> str:
    """Billion laughs: nine levels of nine aliases, 9**9 x's once expanded."""
    lines = ["a: &a [x, x, x, x, x, x, x, x, x]"]
    for prev, name in zip("abcdefgh", "bcdefghi"):
        lines.append(f"{name}: &{name} [" + ", ".join([f"*{prev}"] * 9) + "]")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------- probe 1: bombs and sizes
def test_alias_bomb_is_refused_in_well_under_a_second(tmp_path, capsys):
    path = write_text(tmp_path, alias_bomb())
    assert os.path.getsize(path) < 400
    started = time.monotonic()
    assert refused(path) == f"{path}: YAML aliases are not allowed (line 2)"
    assert time.monotonic() - started < 0.5
    check_cli(path, capsys)


def test_alias_bomb_from_the_command_line(tmp_path):
    path = write_text(tmp_path, alias_bomb())
    started = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "bellshadow_ros.cli", "check", path],
                          capture_output=True, text=True, timeout=60, cwd=REPO)
    assert time.monotonic() - started < 20
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr == f"bellshadow: {path}: YAML aliases are not allowed (line 2)\n"


def test_any_alias_is_refused_even_a_harmless_one(tmp_path):
    path = write_text(tmp_path, "bell: &b {n_runs: 10}\nshadow: {period_s: 1}\nx: *b\n")
    assert refused(path) == f"{path}: YAML aliases are not allowed (line 3)"


def test_file_larger_than_the_limit(tmp_path):
    path = write_text(tmp_path, "seed: 1\n" + "#" * MAX_CONFIG_BYTES)
    assert refused(path) == f"{path}: larger than 1048576 bytes"


def test_nesting_deeper_than_the_limit(tmp_path):
    ok = write_text(tmp_path, "constellation: {synthetic: [{kind: polar_ring}]}\n", "ok.yaml")
    load_config(ok)
    path = write_text(tmp_path, "launch: {nodes: " + "[" * 40 + "]" * 40 + "}\n")
    assert refused(path) == f"{path}: nested deeper than 32 levels (line 1)"


def test_too_many_values(tmp_path):
    path = write_text(tmp_path, "constellation: {ids: [" + ", ".join(["a"] * 200_000) + "]}\n")
    started = time.monotonic()
    assert "more than 100000 values" in refused(path)
    assert time.monotonic() - started < 2.0


@pytest.mark.parametrize("text, expected", [
    ("time: {start_utc: '" + "x" * 100_000 + "'}\n", "time.start_utc: not an ISO 8601"),
    ("time:\n  ? " + "k" * 100_000 + "\n  : 1\n", "unknown key"),
    ("hardware: {air_mass: '" + "y" * 100_000 + "'}\n", "is not one of"),
    ("seed: '" + "z" * 100_000 + "'\n", "seed: expected a number"),
    ("bell: {n_runs: [" + ", ".join(["1"] * 50_000) + "]}\n", "bell.n_runs: expected a number"),
    ("recorder: {rrd_path: {" + ", ".join(f"k{i}: v" for i in range(20_000)) + "}}\n",
     "recorder.rrd_path: expected a non-empty string"),
    ("ground_stations: [{id: '" + "s" * 100_000 + "', latitude_deg: 1, longitude_deg: 2}]\n",
     "ground_stations[0].id"),
])
def test_echoed_input_is_cut_short(tmp_path, text, expected):
    path = write_text(tmp_path, text)
    message = refused(path)
    assert expected in message and len(message) - len(path) < 300, message
    assert "..." in message


# ------------------------------------------------- probe 2: keys, numbers, devices, encodings
def test_keys_must_be_strings(tmp_path):
    path = write_text(tmp_path, "1: a\nfoo: b\n")
    assert refused(path) == f"{path}: key 1: keys must be strings (line 1)"
    path = write_text(tmp_path, "time:\n  start_utc: '2026-06-21T00:00:00Z'\n  null: 3\n")
    assert refused(path) == f"{path}: key None: keys must be strings (line 3)"
    path = write_text(tmp_path, "? [a, b]\n: c\n")
    assert refused(path) == f"{path}: key ['a', 'b']: keys must be strings (line 1)"


@pytest.mark.parametrize("text, expected", [
    ("seed: " + "9" * 401, "seed: 99999999999999999999... (401 digits) is above the maximum "
                           "9223372036854775807"),
    ("hardware: {source_rate_hz: " + "9" * 401 + "}",
     "hardware.source_rate_hz: 99999999999999999999... (401 digits) is above the maximum 1e+12"),
    ("bell: {n_runs: -" + "9" * 401 + "}",
     "bell.n_runs: -9999999999999999999... (401 digits) is below the minimum 2"),
    ("station_defaults: {setting_angles_deg: [" + "9" * 401 + "]}",
     "station_defaults.setting_angles_deg[0]: 99999999999999999999... (401 digits) is not a "
     "finite number"),
    ("seed: " + "9" * 5000, "a number of 5000 characters (line 1): at most 1000"),
    ("seed: 0x" + "f" * 990, "digits) is above the maximum 9223372036854775807"),
    ("seed: 1" + ":59" * 330, "digits) is above the maximum 9223372036854775807"),  # base 60
])
def test_huge_numbers_are_out_of_range(tmp_path, text, expected):
    path = write_text(tmp_path, text + "\n")
    message = refused(path)
    assert message.startswith(f"{path}: ") and message.endswith(expected), message


@pytest.mark.parametrize("text", [
    "time: " + "[" * 5000 + "]" * 5000,
    "time: " + "{a: " * 3000 + "}" * 3000,
    "time:\n" + "- " * 5000 + "1",
    "".join("  " * i + "a:\n" for i in range(200)),
])
def test_deep_nesting_is_refused(tmp_path, text):
    path = write_text(tmp_path, text + "\n")
    message = refused(path)   # past 1000 levels libyaml's own limit may come first
    assert "nested deeper than 32 levels" in message or "maximum nesting depth" in message


@pytest.mark.parametrize("text, expected", [
    ("time: {start_utc: !!timestamp 2026-02-30}", "not valid YAML: not a !!timestamp"),
    ("links: {space_links: !!bool maybe}", "not valid YAML: not a !!bool 'maybe' (line 1)"),
    ("seed: !!int twelve", "not valid YAML: not a !!int 'twelve' (line 1)"),
    ("seed: !!python/object:os.system {}", "not valid YAML"),
    ("seed: 1\x00", "1: not valid YAML: unacceptable character #x0000"),
    ("a: 1\n---\nb: 2", "not valid YAML"),
])
def test_values_yaml_cannot_build_are_refused_with_the_line(tmp_path, text, expected):
    path = write_text(tmp_path, text + "\n")
    assert expected in refused(path)


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom", "/dev/null"])
def test_devices_are_not_read(tmp_path, device):
    started = time.monotonic()
    with pytest.raises(ConfigError) as err:
        load_config(device)
    assert str(err.value) == f"{device}: cannot read: a character device, not a regular file"
    # as a TLE file: read when a key names a satellite, and by the ephemeris model
    path = write_cfg(tmp_path, constellation={"tle_files": [device]},
                     link_emulator={"satellite_ids": ["iss_zarya"]})
    assert refused(path) == (f"{path}: constellation.tle_files[0]: {device}: cannot read TLE "
                             "file: a character device, not a regular file")
    path = write_cfg(tmp_path, "model.yaml", constellation={"tle_files": [device]})
    with pytest.raises(ConfigError, match=f"^{path}: constellation.tle_files.0.: {device}: "
                                          "cannot read TLE file: a character device"):
        EphemerisModel.from_config(load_config(path))
    with pytest.raises(OrbitError, match="a character device, not a regular file"):
        load_tle_file(device)
    assert time.monotonic() - started < 2.0


def test_pipes_and_directories_are_not_read(tmp_path):
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    assert refused(str(fifo)) == f"{fifo}: cannot read: a pipe, not a regular file"
    with pytest.raises(OrbitError, match="a pipe, not a regular file"):
        load_tle_file(str(fifo))
    path = write_text(tmp_path, "ground_stations_file: .\n")
    assert refused(path) == (f"{path}: ground_stations_file: {tmp_path}: cannot read: a "
                             "directory, not a regular file")


@pytest.mark.parametrize("data, expected", [
    ("seed: 1\n".encode("utf-16"), "not UTF-8 text (byte 0xff at offset 0)"),
    (b"seed: 1\n\xff\x00\x01", "not UTF-8 text (byte 0xff at offset 8)"),
    (np.random.default_rng(219).bytes(64) + b"\xff", "not UTF-8 text (byte 0x"),  # seeded
    (b"seed: '\xed\xa0\x80'\n", "not UTF-8 text (byte 0xed at offset 7)"),   # a surrogate
])
def test_files_that_are_not_utf8_name_the_file_and_the_byte(tmp_path, data, expected):
    path = write_text(tmp_path, data)
    assert expected in refused(path)
    station_file = write_text(tmp_path, data, "stations.yaml")
    path = write_text(tmp_path, "ground_stations_file: stations.yaml\n", "cfg.yaml")
    assert refused(path).startswith(f"{path}: ground_stations_file: {station_file}: not UTF-8")


def test_utf8_with_a_byte_order_mark_loads(tmp_path):
    path = write_text(tmp_path, "\ufeffseed: 7\n".encode("utf-8"))
    assert load_config(path)["seed"] == 7


# ------------------------------------------------------------------------------ TLE files
@pytest.mark.parametrize("text, expected", [
    (b"\xff" + ISS.encode(), ": not UTF-8 text (byte 0xff at offset 0)"),
    (ISS.replace("0  9998", "0  999\u00e9"), ":2: TLE line 1 has '\u00e9' at column 69: only "
                                            "printable ASCII"),
    (ISS.replace("98067A  ", "98067A\x00 "), ":2: TLE line 1 has '\\x00' at column 16"),
    (ISS.replace("ISS (ZARYA)", "X" * 5000), ":1: expected a name line of at most 69"),
    ("1 " + "9" * 100_000 + "\n" + ISS.splitlines()[2] + "\n",
     ":1: TLE line 1 checksum is '9', expected"),
    ("", ": no element sets in file"),
    ("\n\n   \n", ": no element sets in file"),
    (ISS.splitlines()[0] + "\n", ":1: name line 'ISS (ZARYA)' has no element lines"),
    (ISS.replace("2 25544  51", "2 25545  51").replace("113452", "113453"),
     ":3: line 2 catalogue number"),
])
def test_tle_files_name_the_file_and_the_line(tmp_path, text, expected):
    path = write_text(tmp_path, text, "x.tle")
    with pytest.raises(OrbitError) as err:
        load_tle_file(path)
    message = str(err.value)
    assert message.startswith(path + expected), message
    assert len(message) - len(path) < 200 and "\n" not in message


def test_tle_file_larger_than_the_limit(tmp_path):
    path = tmp_path / "big.tle"
    with open(path, "wb") as f:
        f.truncate(MAX_TLE_FILE_BYTES + 1)     # sparse: nothing is read
    with pytest.raises(OrbitError, match=f"^{path}: larger than {MAX_TLE_FILE_BYTES} bytes$"):
        load_tle_file(str(path))


def test_good_tle_files_still_load(tmp_path):
    path = write_text(tmp_path, "\ufeff" + ISS.replace("\n", "\r\n"), "iss.tle")
    assert [s.id for s in load_tle_file(path)] == ["iss_zarya"]
    path = write_text(tmp_path, ISS.replace("9998\n", "9998 \t\n"), "tabs.tle")   # trailing
    assert [s.id for s in load_tle_file(path)] == ["iss_zarya"]
    assert len(load_tle_file(os.path.join(REPO, "config", "sample.tle"))) >= 2


# ------------------------------------------- probe 3: configs that passed check, then crashed
CROSS = [
    ("start before 1970", dict(time={"start_utc": "1969-12-31T23:59:59Z"}),
     "time.start_utc: 1969-12-31T23:59:59Z is before 1970-01-01T00:00:00Z"),
    ("start after 2038", dict(time={"start_utc": "2038-01-19T03:14:08Z"}),
     "time.start_utc: 2038-01-19T03:14:08Z is after 2038-01-19T03:14:07Z"),
    ("run past 2038", dict(time={"start_utc": "2038-01-19T00:00:00Z", "duration_s": 86400}),
     "time.duration_s: 86400 s from time.start_utc ends after 2038-01-19T03:14:07Z"),
    ("epoch not a time",
     dict(constellation={"synthetic": [{"kind": "polar_ring", "epoch_utc": "noon"}]}),
     "constellation.synthetic[0].epoch_utc: not an ISO 8601 UTC time: 'noon'"),
    ("id_prefix with a dash",
     dict(constellation={"synthetic": [{"kind": "polar_ring", "id_prefix": "sat-a"}]}),
     "constellation.synthetic[0].id_prefix: 'sat-a' must start with a letter"),
    ("id_prefix with a space",
     dict(constellation={"synthetic": [{"kind": "polar_ring", "id_prefix": "a b"}]}),
     "constellation.synthetic[0].id_prefix: 'a b' must start with a letter"),
    ("double downlink to a station that is no id",
     dict(link_emulator={"double_downlink_pairs": ["nyc:bos ton"]}),
     "link_emulator.double_downlink_pairs[0]: 'bos ton' in 'nyc:bos ton' is not a station id"),
    ("swap pair to a station that is no id", dict(link_emulator={"swap_pairs": ["nyc:boston",
                                                                               "d-c:nyc"]}),
     "link_emulator.swap_pairs[1]: 'd-c' in 'd-c:nyc' is not a station id"),
    ("malformed pair", dict(link_emulator={"swap_pairs": ["nyc-boston"]}),
     "link_emulator.swap_pairs[0]: 'nyc-boston' must be two different station ids 'a:b'"),
    ("uplink station that is no id", dict(link_emulator={"uplink_stations": ["nyc", "pa ris"]}),
     "link_emulator.uplink_stations[1]: 'pa ris' is not a station id"),
    ("click link to a station that is no id",
     dict(link_emulator={"click_links": ["ring_00__pa-ris"]}),
     "link_emulator.click_links[0]: 'pa-ris' in 'ring_00__pa-ris' is not a station id"),
    ("click link of an unknown satellite",
     dict(link_emulator={"click_links": ["ring_00__nyc", "ring_07__nyc"]}),
     "link_emulator.click_links[1]: unknown satellite 'ring_07' in 'ring_07__nyc' (known: "
     "ring_00, ring_01)"),
    ("click link that is no link id", dict(link_emulator={"click_links": ["nyc"]}),
     "link_emulator.click_links[0]: 'nyc' is not a link id <satellite>__<station>"),
    ("unknown satellite in the share", dict(link_emulator={"satellite_ids": ["ring_02"]}),
     "link_emulator.satellite_ids[0]: unknown satellite 'ring_02' (known: ring_00, ring_01)"),
    ("reference station that is no id", dict(shadow={"reference_station": "pa ris"}),
     "shadow.reference_station: 'pa ris' is neither a station id nor subsatellite"),
    ("no nodes", dict(launch={"nodes": []}), "launch.nodes: empty: give at least one node"),
    ("two clock owners", dict(launch={"nodes": ["ephemeris", "shadow", "ephemeris"]}),
     "launch.nodes[2]: 'ephemeris' is listed twice"),
    ("unknown node", dict(launch={"nodes": ["ephemeris", "shadows"]}),
     "launch.nodes[1]: 'shadows' is not one of ephemeris, link_emulator, coincidence"),
    ("recording into a directory", dict(recorder={"rrd_path": "/tmp"}),
     "recorder.rrd_path: '/tmp' is a directory"),
    ("test period shorter than a test",
     dict(bell={"t_acq_s": 0.01, "n_runs": 30}, link_emulator={"test_period_s": 0.2}),
     "link_emulator.test_period_s: 0.2 s is shorter than bell.n_runs * bell.t_acq_s = 0.3 s"),
    ("grid step that does not divide 180", dict(shadow={"grid_step_deg": 0.7}),
     "shadow.grid_step_deg: 0.7: 180 / grid_step_deg must be a whole number"),
    ("grid too fine", dict(shadow={"grid_step_deg": 0.1}),
     "shadow.grid_step_deg: 0.1 deg makes a latlon grid of 6480000 cells, more than 4000000"),
    ("equal-area grid too fine", dict(shadow={"grid_step_deg": 0.09, "grid_kind": "equal_area"}),
     "shadow.grid_step_deg: 0.09 deg makes a equal_area grid of"),
]


@pytest.mark.parametrize("case, sections, message", CROSS, ids=[c[0] for c in CROSS])
def test_cross_references_are_refused_by_load_and_check(tmp_path, capsys, case, sections,
                                                        message):
    path = write_cfg(tmp_path, **sections)
    assert message in refused(path)
    assert message in check_cli(path, capsys)


def test_stations_to_be_registered_load_and_are_named(tmp_path):
    """A station that is not configured may register at run time: naming one is no error, and
    the nodes are told which they wait for."""
    from bellshadow_ros.core.config.crossref import waiting_stations
    path = write_cfg(tmp_path, link_emulator={"double_downlink_pairs": ["nyc:philly"],
                                              "click_links": ["ring_00__dc"],
                                              "uplink_stations": ["paris"]},
                     shadow={"reference_station": "tokyo"})
    assert waiting_stations(load_config(path)) == ["dc", "paris", "philly", "tokyo"]


def test_good_cross_references_load(tmp_path):
    from bellshadow_ros.core.config import NODE_NAMES
    path = write_cfg(tmp_path, "ok.yaml",
                     time={"start_utc": "2038-01-19T03:14:07Z"},
                     constellation={"synthetic": [{"kind": "polar_ring", "n_satellites": 2,
                                                   "id_prefix": "Sat_2"}]},
                     launch={"nodes": list(NODE_NAMES)},
                     link_emulator={"click_links": ["Sat_2_01__nyc", "Sat_2_00__nyc__boston"],
                                    "satellite_ids": ["Sat_2_00"],
                                    "double_downlink_pairs": ["nyc:boston"],
                                    "uplink_stations": ["boston"], "test_period_s": 0.03},
                     shadow={"reference_station": "nyc", "grid_step_deg": 0.15},
                     recorder={"rrd_path": str(tmp_path / "x.rrd")})
    cfg = load_config(path)
    assert cfg["link_emulator"]["click_links"][1] == "Sat_2_00__nyc__boston"
    for name in ("default.yaml", "link_graph.yaml", "shadows.yaml", "tle_sample.yaml",
                 "walker_100.yaml"):
        load_config(os.path.join(REPO, "config", name))


def test_launcher_nodes_are_the_schema_node_names():
    from bellshadow_ros.core.config import NODE_NAMES
    assert tuple(NODES) == NODE_NAMES
    assert all(module == f"{name}_node" for name, module in NODES.items())


def test_a_node_refuses_a_cross_reference_as_check_does(tmp_path):
    path = write_cfg(tmp_path, link_emulator={"swap_pairs": ["nyc:pa-ris"]})
    proc = subprocess.run(node_command("link_emulator", path), capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2
    assert f"{path}: link_emulator.swap_pairs[0]: 'pa-ris' in 'nyc:pa-ris' is not a station" \
        in proc.stderr + proc.stdout
