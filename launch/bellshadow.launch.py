"""ros2 launch bellshadow_ros bellshadow.launch.py config_file:=CONFIG.yaml [namespace:=ns]
    [nodes:=link_emulator,bell_test] [shard:=2/2]

Starts the same nodes as ``bellshadow launch CONFIG.yaml`` (the config's launch.nodes), each
in its own process, on a ROS 2 installation (Jazzy or Kilted). Not used by the PyPI set-up,
which has no ``launch`` package.

Restarts follow the config's ``launch.restart`` / ``launch.restart_overrides`` as far as
launch_ros can: a node whose policy is not ``never`` is respawned after any exit
(``respawn``: launch_ros has no on-failure), 0.5 s later, at most 5 times. The ephemeris is
never respawned here: a respawned one would start sim time again at ``start_utc``; only
``bellshadow launch`` resumes it where it stopped.

``namespace`` puts the nodes, their topics and services, and their sim clock (``/clock``
remapped to ``<namespace>/clock``) under one namespace, as ``bellshadow launch --namespace``.
``nodes`` starts these nodes instead of the config's launch.nodes and ``shard`` runs the
sharded kinds (link_emulator, coincidence, bell_test, shadow) as shard k/N
(``<name>_shard<k>of<N>``), as ``bellshadow launch --nodes ... --shard k/N``: one host's share.
"""

import os

import yaml
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from bellshadow_ros.core.shard import SHARDED_NODES, Shard, shard_node_name


def _respawn(launch: dict, name: str) -> bool:
    if name == "ephemeris":
        return False
    policy = (launch.get("restart_overrides") or {}).get(name) or launch.get("restart") \
        or "on-failure"
    return policy != "never"


def _nodes(context):
    config_file = LaunchConfiguration("config_file").perform(context)
    with open(config_file, encoding="utf-8") as f:
        launch = (yaml.safe_load(f) or {}).get("launch") or {}
    nodes = LaunchConfiguration("nodes").perform(context).strip()
    names = ([n.strip() for n in nodes.split(",") if n.strip()] if nodes
             else launch.get("nodes") or ["ephemeris"])
    shard = Shard.parse(LaunchConfiguration("shard").perform(context), "shard")
    namespace = LaunchConfiguration("namespace").perform(context).strip("/")
    remappings = [("/clock", "clock")] if namespace else []
    out = []
    for name in names:
        params = {"config_file": config_file, "use_sim_time": name != "ephemeris"}
        ros_name = name
        if name in SHARDED_NODES and not shard.whole:
            ros_name = shard_node_name(name, shard)
            params["shard"] = str(shard)
        out.append(Node(package="bellshadow_ros", executable=name, name=ros_name,
                        output="screen", namespace=namespace, remappings=remappings,
                        parameters=[params], respawn=_respawn(launch, name),
                        respawn_delay=0.5, respawn_max_retries=5))
    return out


def generate_launch_description():
    default = os.path.join(get_package_share_directory("bellshadow_ros"), "config",
                           "default.yaml")
    actions = [DeclareLaunchArgument("config_file", default_value=default,
                                     description="bellshadow project YAML"),
               DeclareLaunchArgument("namespace", default_value="",
                                     description="namespace of the graph (default: none)"),
               DeclareLaunchArgument("nodes", default_value="",
                                     description="comma-separated nodes to start (default: "
                                                 "the config's launch.nodes)"),
               DeclareLaunchArgument("shard", default_value="1/1",
                                     description="k/N: this host's shard of the sharded "
                                                 "nodes (default: the whole)")]
    if not ({"ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOCALHOST_ONLY"} & set(os.environ)):
        # as bellshadow launch: discovery on this host unless the user chose otherwise
        actions.append(SetEnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"))
    return LaunchDescription(actions + [OpaqueFunction(function=_nodes)])
