"""Which links the graph emulates, in which mode, with which analyser settings.

:func:`plan_links` turns the satellites seen in the geometry and the registered stations into
:class:`LinkSpec` s; :func:`settings_for` gives each link its :class:`~..physics.bell.Settings`;
:class:`LinkPlanner` keeps the plan of a running node up to date.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..physics.bell import Settings
from ..physics.scenarios import DOUBLE_DOWNLINK, SINGLE_DOWNLINK, SINGLE_UPLINK, SWAP
from ..shard import Shard
from .ephemeris import satellites_from_config

MODE_COUNT = "count"
MODE_CLICK = "click"

#: The satellite's analyser angles (party A of a single link), degrees.
SATELLITE_SETTING_ANGLES_DEG = (0.0, 45.0)
#: Angles that make up the CHSH pairs and the key basis, degrees.
CHSH_A_DEG = (0.0, 45.0)
CHSH_B_DEG = (-22.5, 22.5)
KEY_DEG = (0.0, 45.0)



# ----------------------------------------------------------------------------- link plan
@dataclass(frozen=True)
class LinkSpec:
    """One emulated link: id, scenario, satellite, its ground station(s), mode, hardware ends.

    Ends: single links ``a`` = the satellite, ``b`` = the station (the ``<sat>__<station>``
    geometry link); double downlink and swap ``a`` = first station, ``b`` = second, id
    ``<sat>__<station_a>__<station_b>``.  ``hardware_ends`` are published by real hardware
    (stations marked ``hardware_in_the_loop``): the emulator never emulates them.
    """

    link_id: str
    scenario: str
    satellite: str
    stations: tuple
    mode: str
    hardware_ends: tuple = ()

    @property
    def ground_links(self) -> tuple:
        """Ids of the geometry links this link needs (satellite to each station)."""
        return tuple(f"{self.satellite}__{s}" for s in self.stations)

    @property
    def end_ids(self) -> tuple:
        if len(self.stations) == 1:
            return (self.satellite, self.stations[0])
        return tuple(self.stations)

    @property
    def emulated_ends(self) -> tuple:
        return tuple(e for e in ("a", "b") if e not in self.hardware_ends)


def parse_pairs(pairs, key: str) -> list:
    """``['a:b', ...]`` to ``[('a', 'b'), ...]``; ValueError naming ``key`` otherwise."""
    out = []
    for i, p in enumerate(pairs):
        parts = p.split(":")
        if len(parts) != 2 or not all(parts) or parts[0] == parts[1]:
            raise ValueError(f"{key}[{i}]: {p!r} must be two different station ids 'a:b'")
        out.append((parts[0], parts[1]))
    return out


def plan_links(le_cfg: dict, satellites, stations, share=None) -> list:
    """Every link the emulator share ``le_cfg`` (section ``link_emulator``) emulates.

    ``satellites``: satellite ids seen in the geometry; ``stations``: :class:`GroundStation` s.
    Single links (``scenario`` single_downlink / single_uplink) join every satellite of the
    share to every station (stations in ``uplink_stations``: single_uplink whatever
    ``scenario`` says); ``double_downlink_pairs`` and ``swap_pairs`` add the two-station
    links (scenario double_downlink / swap: only the pairs).  A link runs in click mode when
    its id is in ``click_links`` or one of its stations is hardware-in-the-loop; swap links
    always run in count mode (the swap is a count-level model). ``share``: the satellite ids
    planned (a shard's, :func:`share_of`); None: ``satellite_ids``, or all when it is empty.
    """
    if share is None:
        share = set(le_cfg["satellite_ids"]) if le_cfg["satellite_ids"] else None
    sats = [s for s in satellites if share is None or s in share]
    by_id = {st.id: st for st in stations}
    click = set(le_cfg["click_links"])
    out = []
    scen = le_cfg["scenario"]
    uplink = set(le_cfg.get("uplink_stations", ()))
    for sat in sats:
        for st in stations:
            if scen not in (SINGLE_DOWNLINK, SINGLE_UPLINK) and st.id not in uplink:
                continue
            lid = f"{sat}__{st.id}"
            hw = ("b",) if st.hardware_in_the_loop else ()
            mode = MODE_CLICK if (hw or lid in click) else MODE_COUNT
            out.append(LinkSpec(lid, SINGLE_UPLINK if st.id in uplink else scen, sat,
                                (st.id,), mode, hw))
        for group, key in ((DOUBLE_DOWNLINK, "double_downlink_pairs"), (SWAP, "swap_pairs")):
            for a, b in parse_pairs(le_cfg[key], f"link_emulator.{key}"):
                if a not in by_id or b not in by_id:
                    continue
                lid = f"{sat}__{a}__{b}"
                hw = tuple(e for e, s in (("a", a), ("b", b)) if by_id[s].hardware_in_the_loop)
                mode = MODE_CLICK if (group != SWAP and (hw or lid in click)) else MODE_COUNT
                out.append(LinkSpec(lid, group, sat, (a, b), mode, hw if group != SWAP else ()))
    return out


# ----------------------------------------------------------------------------- settings
def _index_of(angles, value):
    for i, a in enumerate(angles):
        d = (a - value) % 180.0
        if min(d, 180.0 - d) < 1e-9:
            return i
    return None


def link_settings(angles_a_deg, probs_a, angles_b_deg, probs_b, key_settings=True) -> Settings:
    """:class:`Settings` of a link from both parties' angle lists.

    CHSH pairs: A's {0, 45} deg and B's {-22.5, +22.5} deg where present (else each list's first
    two angles); key settings: {0, 45} deg at both ends where both have them and
    ``key_settings`` is set.
    """
    def chsh(angles, want):
        idx = [_index_of(angles, w) for w in want]
        if None in idx:
            if len(angles) < 2:
                raise ValueError(f"setting angles {tuple(angles)}: need at least 2 for CHSH")
            return (0, 1)
        return tuple(idx)
    key_a = key_b = ()
    if key_settings:
        ka = [_index_of(angles_a_deg, w) for w in KEY_DEG]
        kb = [_index_of(angles_b_deg, w) for w in KEY_DEG]
        if None not in ka and None not in kb:
            key_a, key_b = tuple(ka), tuple(kb)
    return Settings(angles_a_deg=tuple(angles_a_deg), angles_b_deg=tuple(angles_b_deg),
                    probs_a=tuple(probs_a) if probs_a else None,
                    probs_b=tuple(probs_b) if probs_b else None,
                    chsh_a=chsh(angles_a_deg, CHSH_A_DEG), chsh_b=chsh(angles_b_deg, CHSH_B_DEG),
                    key_a=key_a, key_b=key_b)


def settings_for(spec: LinkSpec, stations: dict, key_settings=True) -> Settings:
    """Settings of a link: single links satellite (A) vs station (B); else station vs station."""
    if len(spec.stations) == 1:
        st = stations[spec.stations[0]]
        return link_settings(SATELLITE_SETTING_ANGLES_DEG, None, st.setting_angles_deg,
                             st.setting_probabilities, key_settings)
    sa, sb = stations[spec.stations[0]], stations[spec.stations[1]]
    return link_settings(sa.setting_angles_deg, sa.setting_probabilities,
                         sb.setting_angles_deg, sb.setting_probabilities, key_settings)



class LinkPlanner:
    """The link plan of a node, kept up to date as satellites and stations come and go.

    ``le_cfg`` is the config's ``link_emulator`` section (its ``satellite_ids`` select the
    node's share; empty: every satellite); ``share`` (a set of satellite ids) overrides it.
    :meth:`update` replans only when the satellites or the stations changed; ``plan`` maps
    link id -> ``(LinkSpec, Settings)``.
    """

    def __init__(self, le_cfg: dict, key_settings: bool = True, share=None):
        self.le_cfg = le_cfg
        self.share = None if share is None else set(share)
        self.key_settings = key_settings
        self.satellites: list = []
        self.stations: dict = {}
        self.plan: dict = {}
        self.version = 0
        self._key = None
        self._stations_version = 0

    def set_stations(self, stations: dict) -> None:
        """Replace the registered stations (id -> :class:`~..earth.stations.GroundStation`)."""
        self.stations = dict(stations)
        self._stations_version += 1

    def set_satellites(self, satellites) -> None:
        """Replace the satellite ids seen in the geometry (kept sorted)."""
        self.satellites = sorted(satellites)

    def update(self) -> tuple[list, list]:
        """Replan if anything changed: ``(new link ids, [(link id, reason), ...] refused)``."""
        key = (tuple(self.satellites), self._stations_version)
        if key == self._key:
            return [], []
        self._key = key
        plan, refused = {}, []
        for spec in plan_links(self.le_cfg, self.satellites, list(self.stations.values()),
                               self.share):
            try:
                plan[spec.link_id] = (spec, settings_for(spec, self.stations, self.key_settings))
            except ValueError as e:
                refused.append((spec.link_id, str(e)))
        new = [lid for lid in plan if lid not in self.plan]
        self.plan = plan
        self.version += 1
        return new, refused


def share_of(cfg: dict, satellite_ids=None):
    """The satellite ids a node plans: ``satellite_ids`` (None: every satellite) narrowed to
    the config's ``shard`` (:class:`~..shard.Shard`; its share of the constellation in the
    config's order); None when that is every satellite."""
    shard = cfg["shard"]
    if shard.whole:
        return None if satellite_ids is None else set(satellite_ids)
    owned = owned_satellites(cfg, shard)
    return owned if satellite_ids is None else owned & set(satellite_ids)


def owned_satellites(cfg: dict, shard: Shard) -> set:
    """The ids of the config's satellites that ``shard`` owns (:meth:`Shard.satellites`)."""
    return set(shard.satellites([s.id for s in satellites_from_config(cfg)]))
