"""The link plan of a node that serves every link of the graph (bell_test, coincidence)."""

from __future__ import annotations

from bellshadow_msgs.msg import GroundStationArray, LinkGeometryArray

from ...core.graph.links import KIND_SPACE_GROUND
from ...core.graph.plan import LinkPlanner
from .convert import stations_from_msg
from .names import TOPIC_GROUND_STATIONS, TOPIC_LINK_GEOMETRY
from .qos import LATCHED, RELIABLE


class PlanFollower:
    """Follows /links/geometry and /ground_stations and keeps a :class:`LinkPlanner` of every
    satellite's links; calls ``on_link(spec, settings)`` once for each link that appears."""

    def __init__(self, node, le_cfg: dict, key_settings: bool, stats, on_link):
        self.logger = node.get_logger()
        self.stats = stats
        self.on_link = on_link
        self.planner = LinkPlanner(dict(le_cfg, satellite_ids=[]), key_settings)
        self._seen = set()
        node.create_subscription(LinkGeometryArray, TOPIC_LINK_GEOMETRY, self._on_geometry,
                                 RELIABLE)
        node.create_subscription(GroundStationArray, TOPIC_GROUND_STATIONS, self._on_stations,
                                 LATCHED)

    @property
    def plan(self) -> dict:
        return self.planner.plan

    def _on_stations(self, msg) -> None:
        self.planner.set_stations(stations_from_msg(msg, self.stats.refuse))
        self._replan()

    def _on_geometry(self, msg) -> None:
        sats = {g.end_a for g in msg.links if g.kind == KIND_SPACE_GROUND}
        if sorted(sats) != self.planner.satellites:
            self.planner.set_satellites(sats)
            self._replan()

    def _replan(self) -> None:
        _, refused = self.planner.update()
        for lid, why in refused:
            self.stats.refuse("link", f"{lid}: {why}")
        for lid, (spec, settings) in self.planner.plan.items():
            if lid not in self._seen:
                self._seen.add(lid)
                self.on_link(spec, settings)
                self.logger.info(f"link {lid} ({spec.scenario}, {spec.mode} mode)")
