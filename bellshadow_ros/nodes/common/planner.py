"""The link plan of a node that serves every link of the graph, or of its shard (bell_test,
coincidence)."""

from __future__ import annotations

import time

from bellshadow_msgs.msg import Ephemeris, GroundStationArray

from ...core.graph.inputs import valid_id
from ...core.graph.plan import LinkPlanner, share_of
from .convert import configured_inputs, stations_from_msg
from .diagnostics import clip
from .names import TOPIC_EPHEMERIS, TOPIC_GROUND_STATIONS
from .qos import LATCHED, RELIABLE
from .sources import Sources

#: A plan change of at most this many links logs a line a link; a larger one a line for them
#: all, naming the first SOME_LINKS (the rest counted).
LOGGED_LINKS = 100
SOME_LINKS = 20


class PlanFollower:
    """Follows the ephemerides and /ground_stations and keeps a :class:`LinkPlanner` of every
    satellite's links (the satellites of the latest ephemeris, narrowed to the config's
    constellation and shard: the same links the ephemeris gives geometry for); calls
    ``on_link(spec, settings)`` once for each link that appears, and
    ``on_gone(link_id)`` for each that leaves the plan (its station left): the node releases
    the link's subscriptions, publishers and state.
    Both inputs are used only from the ephemeris (:class:`.sources.Sources`, also the node's
    check of its other streams: :attr:`sources`)."""

    def __init__(self, node, cfg: dict, stats, on_link, on_gone=None):
        self.logger = node.get_logger()
        self.stats = stats
        self.on_link, self.on_gone = on_link, on_gone
        # every satellite's links, or the config's shard of them (core/shard.py)
        self.planner = LinkPlanner(dict(cfg["link_emulator"], satellite_ids=[]),
                                   cfg["bell"]["key_settings"], share=share_of(cfg))
        self.satellites, self.configured = configured_inputs(cfg)
        # the configured stations from the start (/ground_stations keeps every one of them;
        # its latched message adds the registered ones)
        self.planner.set_stations(self.configured)
        self._seen = set()
        self._heard = time.monotonic()       # wall time of the last ephemeris (or the start)
        # the ephemeris (100 satellites: ~15 kB) and not the link geometry (5000 links: ~700 kB
        # to convert): planning needs only the satellite ids
        self.sources = Sources(node, cfg["sources"])
        self.sources.subscribe(Ephemeris, TOPIC_EPHEMERIS, "ephemeris",
                               self._on_ephemeris, RELIABLE, stats.refuse, "ephemeris")
        self.sources.subscribe(GroundStationArray, TOPIC_GROUND_STATIONS, "ephemeris",
                               self._on_stations, LATCHED, stats.refuse, "stations")

    @property
    def plan(self) -> dict:
        return self.planner.plan

    def _on_stations(self, msg) -> None:
        self.planner.set_stations(stations_from_msg(msg, self.stats.refuse, self.configured))
        self._replan()

    @property
    def ephemeris_age_s(self) -> float:
        """Wall seconds since the last ephemeris (since the start before the first)."""
        return time.monotonic() - self._heard

    def _on_ephemeris(self, msg) -> None:
        self._heard = time.monotonic()
        ids = [s.id for s in msg.satellites]
        bad = [i for i in ids if i not in self.satellites]
        if bad:
            # the ephemeris lists the configured constellation, nothing else: a message that
            # does not is faulty, and changes no plan
            why = ("is not an id (letters, digits and _, starting with a letter)"
                   if not valid_id(bad[0]) else "is not in the configured constellation")
            self.stats.refuse("ephemeris", f"{len(bad)} satellite(s) left out, e.g. satellite "
                                           f"{clip(bad[0], 64)!r} {why}; the message "
                                           "changes no link")
            return
        sats = set(ids)
        if sorted(sats) != self.planner.satellites:
            self.planner.set_satellites(sats)
            self._replan()

    def _replan(self) -> None:
        _, refused = self.planner.update()
        for lid, why in refused:
            self.stats.refuse("link", f"{lid}: {why}")
        gone = sorted(self._seen - set(self.planner.plan))
        for lid in gone:
            self._seen.discard(lid)
            if self.on_gone is not None:
                self.on_gone(lid)
        if len(gone) > LOGGED_LINKS:        # a line for them all, not one a link (100 000)
            self.logger.info(f"{len(gone)} links gone, their state released: {_some(gone)}")
        for lid in (gone if len(gone) <= LOGGED_LINKS else ()):
            self.logger.info(f"link {lid} gone: its state is released")
        new = {}
        for lid, (spec, settings) in self.planner.plan.items():
            if lid not in self._seen:
                self._seen.add(lid)
                self.on_link(spec, settings)
                new.setdefault(f"{spec.scenario}, {spec.mode} mode", []).append(lid)
        many = sum(len(lids) for lids in new.values()) > LOGGED_LINKS
        for kind, lids in new.items():
            if many:
                self.logger.info(f"{len(lids)} new links ({kind}): {_some(lids)}")
                continue
            for lid in lids:
                self.logger.info(f"link {lid} ({kind})")


def _some(ids: list, n: int = SOME_LINKS) -> str:
    """The first ``n`` of ``ids``, and how many more."""
    more = f" and {len(ids) - n} more" if len(ids) > n else ""
    return ", ".join(ids[:n]) + more
