"""The nodes' config keys as ROS 2 parameters: declared with descriptors, set from a
`--params-file` that `bellshadow params` writes, validated on set, applied after set, read-only
where they cannot change live."""

from __future__ import annotations

import subprocess
import sys

import pytest
import yaml
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rosgraph_msgs.msg import Clock
from rosproc import Inbox, NodeProcess, spin_until, write_graph_config

from bellshadow_ros.core.config import load_config
from bellshadow_ros.core.config.params import (
    NODE_SECTIONS,
    parameter_specs,
    params_file,
    with_parameters,
)
from bellshadow_ros.core.config.schema import Config
from bellshadow_ros.core.fields import item_model
from bellshadow_ros.nodes import common

CONFIG = {"time": {"start_utc": "2026-06-21T00:05:00Z", "time_scale": 1.0},
          "constellation": {"synthetic": [{"kind": "polar_ring", "n_satellites": 1}]},
          "ground_stations": [{"id": "nyc", "latitude_deg": 40.71, "longitude_deg": -74.0}]}


@pytest.fixture
def cfg_path(tmp_path):
    return write_graph_config(tmp_path, CONFIG)


# ---------------------------------------------------------------------- the core, no processes

def test_every_scalar_key_of_a_nodes_sections_is_a_parameter(cfg_path):
    cfg = load_config(cfg_path)
    for node, sections in NODE_SECTIONS.items():
        names = {s.name for s in parameter_specs(cfg, node)}
        for section in sections:
            for key, field in item_model(Config.model_fields[section].annotation) \
                    .model_fields.items():
                if item_model(field.annotation) is None:      # not a nested mapping
                    assert f"{section}.{key}" in names, (node, section, key)
    specs = {s.name: s for s in parameter_specs(cfg, "ephemeris")}
    rate = specs["ephemeris.rate_hz"]
    assert (rate.kind, rate.unit, rate.lo, rate.hi, rate.live) == ("double", "Hz", 1e-3, 100.0,
                                                                 False)
    assert specs["time.time_scale"].live and specs["time.clock_rate_hz"].live
    assert specs["hardware.air_mass"].choices == ("secz", "kasten_young")


def test_parameter_values_are_checked_as_the_file_is(cfg_path):
    cfg = load_config(cfg_path)
    assert with_parameters(cfg, {"bell.n_runs": 40})["bell"]["n_runs"] == 40
    with pytest.raises(ValueError, match=r"parameter bell\.n_runs: 1 is below the minimum 2"):
        with_parameters(cfg, {"bell.n_runs": 1})
    with pytest.raises(ValueError, match=r"parameter shadow\.grid_kind: 'hex' is not one of"):
        with_parameters(cfg, {"shadow.grid_kind": "hex"})
    # cross-references too: the window schedule needs room for n_runs windows
    with pytest.raises(ValueError, match=r"test_period_s.*with parameters bell\.n_runs"):
        with_parameters(cfg, {"bell.n_runs": 5000, "bell.t_acq_s": 0.01})


def test_bellshadow_params_writes_a_params_file_of_the_config(cfg_path, tmp_path):
    out = tmp_path / "params.yaml"
    run = subprocess.run([sys.executable, "-m", "bellshadow_ros.cli", "params", cfg_path,
                          "--namespace", "bs1", "-o", str(out)], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 0, run.stderr
    doc = yaml.safe_load(out.read_text())
    cfg = load_config(cfg_path)
    assert set(doc) == {f"/bs1/{n}" for n in cfg["launch"]["nodes"]}
    eph = doc["/bs1/ephemeris"]["ros__parameters"]
    assert eph["config_file"] == cfg["_path"]
    assert eph["time"]["start_utc"] == "2026-06-21T00:05:00Z"
    assert eph["ephemeris"]["rate_hz"] == 1.0
    assert params_file(cfg, ["bell_test"]).count("ros__parameters") == 1


# ---------------------------------------------------------------------- the nodes

def test_a_params_file_configures_a_node_and_descriptors_tell_unit_and_range(cfg_path,
                                                                             tmp_path, probe):
    cfg = load_config(cfg_path)
    doc = yaml.safe_load(params_file(cfg, ["bell_test"]))
    doc["/bell_test"]["ros__parameters"]["bell"]["n_runs"] = 40
    doc["/bell_test"]["ros__parameters"]["bell"]["n_sigma"] = 2.5
    path = tmp_path / "bell_test.yaml"
    path.write_text(yaml.safe_dump(doc))
    node = NodeProcess("bell_test", cfg_path, ros_args=["--params-file", str(path)])
    try:
        assert node.wait_for_output("n_runs 40, ", 30), node.output()
        assert "n_sigma 2.5" in node.output()
        client = AsyncParameterClient(probe, "bell_test")
        assert client.wait_for_services(timeout_sec=20)
        future = client.describe_parameters(["bell.t_acq_s", "bell.n_runs",
                                             "bell.accidental_model"])
        assert spin_until(probe, future.done, 20)
        t_acq, n_runs, model = future.result().descriptors
        assert t_acq.type == ParameterType.PARAMETER_DOUBLE and t_acq.read_only
        assert "unit: s" in t_acq.description
        assert (t_acq.floating_point_range[0].from_value,
                t_acq.floating_point_range[0].to_value) == (1e-6, 10.0)
        assert (n_runs.integer_range[0].from_value, n_runs.integer_range[0].to_value) == \
            (2, 100000)
        assert "one of physical" in model.description
        # read-only: refused, and the node says so
        future = client.set_parameters([Parameter("bell.n_runs", value=50)])
        assert spin_until(probe, future.done, 20)
        result = future.result().results[0]
        assert not result.successful and "read-only" in result.reason.lower()
    finally:
        node.stop()


def test_a_bad_parameter_stops_the_start_with_its_name(cfg_path):
    for params, want in (({"bell.n_runs": 1}, "parameter bell.n_runs: Parameter bell.n_runs out "
                                              "of range. Min: 2, Max: 100000, value: 1"),
                         ({"bell.t_acq_s": 1}, "parameter bell.t_acq_s: Trying to set parameter "
                                               "'bell.t_acq_s' to '1' of type 'INTEGER', "
                                               "expecting type 'DOUBLE'")):
        node = NodeProcess("bell_test", cfg_path, params)
        try:
            node.proc.wait(timeout=30)
        finally:
            node.stop()
        assert node.proc.returncode == 2, node.output()
        assert want in node.output(), node.output()
        assert "Traceback" not in node.output()


def test_live_parameters_are_validated_then_applied(tmp_path, probe):
    # the graph is the ephemeris alone (its start gate waits for no other node)
    node = NodeProcess("ephemeris", write_graph_config(tmp_path, dict(
        CONFIG, launch={"nodes": ["ephemeris"]})))
    clock = Inbox(probe, Clock, common.TOPIC_CLOCK, common.CLOCK)
    try:
        assert node.wait_for_output("sim start", 30), node.output()
        client = AsyncParameterClient(probe, "ephemeris")
        assert client.wait_for_services(timeout_sec=20)

        def set_(name, value):
            future = client.set_parameters([Parameter(name, value=value)])
            assert spin_until(probe, future.done, 20)
            return future.result().results[0]

        def clock_hz(wall_s=2.0):
            spin_until(probe, lambda: False, 0.5)      # settle after a change
            n0 = len(clock.msgs)
            spin_until(probe, lambda: False, wall_s)
            return (len(clock.msgs) - n0) / wall_s

        assert clock_hz() > 25                           # 50 Hz by default
        r = set_("time.clock_rate_hz", 5.0)
        assert r.successful, r.reason
        assert clock_hz(3.0) < 8                         # 5 Hz now
        assert node.wait_for_output("parameter time.clock_rate_hz set to 5.0: applied", 5)
        r = set_("time.clock_rate_hz", 5000.0)            # out of its range: refused
        assert not r.successful
        r = set_("ephemeris.rate_hz", 2.0)                # read-only: the link nodes follow it
        assert not r.successful and "read-only" in r.reason.lower()
        r = set_("time.time_scale", -1.0)
        assert not r.successful
        assert node.alive(), node.output()
    finally:
        node.stop()
