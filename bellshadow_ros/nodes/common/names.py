"""Topic and service names of the graph, each defined once.

They are relative (ROS 2 name resolution puts them in the node's namespace), so that
``bellshadow launch CONFIG --namespace bs1`` gives ``/bs1/bell_tests`` and two graphs share a
domain side by side. Two names stay absolute, as ROS has them: ``/clock`` (rclpy's time source
subscribes to it; a namespaced graph remaps it with ``-r /clock:=clock``, see
:func:`namespace_args`) and ``/diagnostics`` (the aggregator's topic; each status names its
node's fully qualified name).
"""

import re

from ...core.shard import Shard

__all__ = ["batch_kind", "SERVICE_COMPUTE", "SERVICE_REGISTER", "TOPIC_BELL_TESTS", "TOPIC_CLOCK",
           "TOPIC_DIAGNOSTICS", "TOPIC_EPHEMERIS", "TOPIC_GROUND_STATIONS",
           "TOPIC_LINK_GEOMETRY", "TOPIC_TABLES_TALLY", "TOPIC_WINDOW_TALLY", "geometry_shard",
           "namespace_args", "per_link_bell_id",
           "per_link_kind", "topic_bell", "topic_clicks", "topic_clicks_batch", "topic_counts",
           "topic_counts_batch", "topic_emulated_clicks", "topic_link_geometry",
           "topic_batches", "topic_shadow", "topic_station_bell", "topic_station_clicks",
           "topic_station_passes", "window_topics"]

TOPIC_CLOCK = "/clock"
TOPIC_DIAGNOSTICS = "/diagnostics"
TOPIC_EPHEMERIS = "constellation/ephemeris"
TOPIC_LINK_GEOMETRY = "links/geometry"
TOPIC_GROUND_STATIONS = "ground_stations"
SERVICE_REGISTER = "ground_stations/register"
TOPIC_BELL_TESTS = "bell_tests"
SERVICE_COMPUTE = "shadows/compute"
#: rosgraph_msgs/Clock, transient local: the sim time at which the clock owner ended the run
#: (``time.duration_s`` reached); nodes whose clock owner runs elsewhere end on it (run.py).
TOPIC_RUN_END = "run_end"
#: What such a node logs as it ends with the run (the launcher's sign that the graph ended).
RUN_END_MARK = "the run ended"
#: bellshadow_msgs/WindowTally, transient local (qos.TALLY): the windows a link emulator has
#: published per window topic, about once a wall second and once more at its stop (every shard
#: on this one topic, each message naming its node).
TOPIC_WINDOW_TALLY = "link_emulator/windows_published"
#: The same of coincidence (its tables per counts topic), read by bell_test at its stop.
TOPIC_TABLES_TALLY = "coincidence/windows_published"
_PER_LINK_BELL = re.compile(r"^links/([A-Za-z0-9_]+)/bell$")
_GEOMETRY_SHARD = re.compile(r"^links/geometry/shard(\d{1,4})of(\d{1,4})$")
_BATCHES = re.compile(r"(?:^|/)batches/(?:shard\d{1,4}of\d{1,4}/)?(counts|bell)$")
_PER_LINK = re.compile(r"^links/[A-Za-z0-9_]+/(bell|counts_batch|counts|clicks_batch|clicks)"
                       r"(/[ab])?$")


def window_topics(mode: str, link_id: str, batch: bool) -> list[str]:
    """The window topics of a link: ``mode`` count: its counts; click: both ends' clicks and
    the counts the coincidence node makes of them (their batch topics with ``batch``:
    ``link_emulator.click_batch_windows`` > 1)."""
    if mode == "count":
        return [topic_counts(link_id)]
    if batch:
        return [topic_clicks_batch(link_id, "a"), topic_clicks_batch(link_id, "b"),
                topic_counts_batch(link_id)]
    return [topic_clicks(link_id, "a"), topic_clicks(link_id, "b"), topic_counts(link_id)]


def topic_link_geometry(shard: Shard) -> str:
    """LinkGeometryArray of every link (``links/geometry``, the whole), or of the links shard
    ``k/N`` owns (``links/geometry/shard<k>of<N>``): a link emulator shard deserialises only its
    own share of a large constellation's links. The ephemeris publishes a shard's topic while
    it has readers (:func:`geometry_shard`)."""
    if shard.whole:
        return TOPIC_LINK_GEOMETRY
    return f"{TOPIC_LINK_GEOMETRY}/shard{shard.index}of{shard.count}"


def topic_batches(kind: str, shard: Shard) -> str:
    """The batched data plane's topic of ``kind`` (``counts``: LinkCountsBatch of the count
    links' windows; ``bell``: BellTestArray of their tests) for the whole graph
    (``batches/<kind>``) or shard ``k/N`` (``batches/shard<k>of<N>/<kind>``): one topic per
    shard, however many links (``link_emulator.data_plane: batched``)."""
    if shard.whole:
        return f"batches/{kind}"
    return f"batches/shard{shard.index}of{shard.count}/{kind}"


def batch_kind(topic: str) -> str | None:
    """``counts`` or ``bell`` for a topic of the batched data plane (:func:`topic_batches`;
    relative, or fully qualified in any namespace), else None."""
    m = _BATCHES.search(topic)
    return m.group(1) if m else None


def geometry_shard(topic: str, namespace: str) -> Shard | None:
    """The shard of a fully qualified per-shard geometry topic in ``namespace``
    (``/bs1/links/geometry/shard2of3`` in ``/bs1`` -> 2/3), else None."""
    prefix = namespace.rstrip("/") + "/"
    m = _GEOMETRY_SHARD.match(topic[len(prefix):]) if topic.startswith(prefix) else None
    if m is None:
        return None
    k, n = int(m.group(1)), int(m.group(2))
    return Shard(k, n) if 1 <= k <= n and n > 1 else None


def topic_clicks(link_id: str, end: str) -> str:
    """DetectorClicks of end ``a`` or ``b`` of a link."""
    return f"links/{link_id}/clicks/{end}"


def topic_emulated_clicks(link_id: str, end: str) -> str:
    """DetectorClicks the emulator draws for end ``a`` or ``b`` of a click-mode link when that
    end is a hardware-in-the-loop station's: not used by the graph (the station publishes the
    end's clicks); a stand-in telescope for a station without one, or a reference."""
    return f"links/{link_id}/emulated_clicks/{end}"


def topic_counts(link_id: str) -> str:
    """CoincidenceCounts of a link, one per window."""
    return f"links/{link_id}/counts"


def topic_clicks_batch(link_id: str, end: str) -> str:
    """DetectorClicksBatch of end ``a`` or ``b`` of a click-mode link, several windows each
    (``link_emulator.click_batch_windows`` > 1)."""
    return f"links/{link_id}/clicks_batch/{end}"


def topic_counts_batch(link_id: str) -> str:
    """CoincidenceCountsBatch of a click-mode link, several windows each
    (``link_emulator.click_batch_windows`` > 1)."""
    return f"links/{link_id}/counts_batch"


def topic_bell(link_id: str) -> str:
    """BellTest of a link, one per test."""
    return f"links/{link_id}/bell"


def topic_station_bell(station_id: str) -> str:
    """BellTest of every link of a ground station, one per test, whatever satellite: what a
    station team reads (each names its link)."""
    return f"stations/{station_id}/bell"


def topic_station_clicks(station_id: str) -> str:
    """DetectorClicks a hardware-in-the-loop station publishes for all of its links, one per
    window, each naming its link and end (``link_id``, ``end``)."""
    return f"stations/{station_id}/clicks"


def topic_station_passes(station_id: str) -> str:
    """StationPasses of a ground station: the satellites passing over it (transient local)."""
    return f"stations/{station_id}/passes"


def topic_shadow(scenario: str) -> str:
    """BellShadow messages of a scenario."""
    return f"shadows/{scenario}"


def per_link_bell_id(topic: str, namespace: str) -> str | None:
    """The link id of a fully qualified per-link BellTest topic in ``namespace``
    (``/bs1/links/x__y/bell`` in ``/bs1`` -> ``x__y``), else None."""
    prefix = namespace.rstrip("/") + "/"
    if not topic.startswith(prefix):
        return None
    m = _PER_LINK_BELL.match(topic[len(prefix):])
    return m.group(1) if m else None


def per_link_kind(topic: str, namespace: str) -> str | None:
    """``bell``, ``counts``, ``clicks``, ``counts_batch`` or ``clicks_batch`` for a fully
    qualified per-link topic in ``namespace``, else None."""
    prefix = namespace.rstrip("/") + "/"
    if not topic.startswith(prefix):
        return None
    m = _PER_LINK.match(topic[len(prefix):])
    if m is None or (m.group(1) in ("clicks", "clicks_batch")) != bool(m.group(2)):
        return None
    return m.group(1)


def namespace_args(namespace: str) -> list[str]:
    """The ``--ros-args`` that put a node into ``namespace`` with its graph's own sim clock
    (``/clock`` remapped to ``<namespace>/clock``); none for the root namespace."""
    ns = "/" + namespace.strip("/")
    if ns == "/":
        return []
    return ["-r", f"__ns:={ns}", "-r", f"{TOPIC_CLOCK}:={TOPIC_CLOCK.lstrip('/')}"]
