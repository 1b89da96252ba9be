"""A ground station's side of the graph: registry, names, schedule, clicks out, verdicts in.

The names and QoS profiles here are the graph's (``bellshadow_ros.nodes.common``): the test of
the example client checks that they are equal, so a station built on this kit stays
compatible.  Nothing here checks a station's numbers: the graph's registry does, and a JOIN it
refuses raises :class:`RuntimeError` with the registry's reason (naming the field).
"""

from __future__ import annotations

import array
import secrets
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone

import numpy as np
import rclpy
import rclpy.executors
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from bellshadow_msgs.msg import (
    BellTest,
    BellTestArray,
    DetectorClicks,
    Ephemeris,
    GroundStation,
    LinkGeometry,
    LinkGeometryArray,
    StationPasses,
)
from bellshadow_msgs.srv import RegisterGroundStation

NS_PER_S = 1_000_000_000

# ----------------------------------------------------------------------------- names and QoS
TOPIC_CLOCK = "/clock"
TOPIC_EPHEMERIS = "constellation/ephemeris"
TOPIC_LINK_GEOMETRY = "links/geometry"
TOPIC_BELL_TESTS = "bell_tests"
SERVICE_REGISTER = "ground_stations/register"
#: Wall seconds before a question a service left unanswered is asked again (``Station._asked``).
ASK_AGAIN_S = 5.0

#: Ephemerides, geometry, test summaries: reliable, volatile.
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
#: State a late joiner needs at once (the station registry): transient local.
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Clicks and Bell tests: reliable and keep-all (a slow reader slows the writer, no loss).
STREAM = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
#: A link's Bell tests: reliable, the last 1000 held for a reader that joins late.
VERDICTS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: The parameter override that puts a node on the graph's sim clock (``/clock``).
SIM_TIME = Parameter("use_sim_time", value=True)


def link_id(satellite_id: str, station_id: str) -> str:
    """The id of the link from a satellite to a station: ``<sat>__<station>``."""
    return f"{satellite_id}__{station_id}"


def topic_clicks(link: str, end: str = "b") -> str:
    """DetectorClicks of end ``a`` (satellite) or ``b`` (station) of a link."""
    return f"links/{link}/clicks/{end}"


def topic_bell(link: str) -> str:
    """BellTest verdicts of a link, one per test."""
    return f"links/{link}/bell"


def topic_station_bell(station: str) -> str:
    """BellTest verdicts of every link of a station (whatever satellite), one per test, each
    naming its link."""
    return f"stations/{station}/bell"


def topic_station_clicks(station: str) -> str:
    """DetectorClicks a hardware station publishes for all its links, one per window, each
    naming its link and end."""
    return f"stations/{station}/clicks"


def topic_station_passes(station: str) -> str:
    """StationPasses of a station: the satellites passing over it (transient local), at the
    first sample and at every rise and set."""
    return f"stations/{station}/passes"


def topic_emulated_clicks(link: str, end: str = "b") -> str:
    """DetectorClicks the graph's emulator draws for a hardware station's end (while read):
    entangled with the satellite end's clicks, unused by the graph; a stand-in telescope."""
    return f"links/{link}/emulated_clicks/{end}"


def namespace_args(namespace: str) -> list:
    """``--ros-args`` that put a node into a graph's ``namespace`` (``bellshadow launch
    --namespace``), with that graph's own ``clock``; none for ``/``."""
    ns = "/" + namespace.strip("/")
    if ns == "/":
        return []
    return ["-r", f"__ns:={ns}", "-r", f"{TOPIC_CLOCK}:={TOPIC_CLOCK.lstrip('/')}"]


def utc_to_unix_ns(text: str) -> int:
    """Integer ns since the Unix epoch of an ISO 8601 UTC instant (``2026-06-21T00:01:00Z``),
    whole seconds (as the graph reads ``time.start_utc``)."""
    dt = datetime.fromisoformat(text.strip().replace("Z", "+00:00"))
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=timezone.utc)
    return int(round(dt.timestamp())) * NS_PER_S


# ----------------------------------------------------------------------------- geometry
#: The columns of a LinkGeometryArray (row i of each is link i; its fields but the header
#: and the satellites covered), as LinkGeometry names them.
GEOMETRY_COLUMNS = tuple(f for f in LinkGeometryArray.get_fields_and_field_types()
                         if f not in ("header", "satellite_ids"))


def _columns_agree(msg: LinkGeometryArray) -> bool:
    return all(len(getattr(msg, name)) == len(msg.link_id) for name in GEOMETRY_COLUMNS)


def station_rows(msg: LinkGeometryArray, station_id: str, checked: bool = False) -> dict:
    """``{link id: LinkGeometry}`` of the links of ``msg`` whose end_b is ``station_id`` ({}
    when the columns are not all of one length; ``checked``: known to be)."""
    if not (checked or _columns_agree(msg)):
        return {}
    rows = np.flatnonzero(np.array(msg.end_b, dtype=object) == station_id).tolist()
    return {msg.link_id[i]: LinkGeometry(**{name: getattr(msg, name)[i]
                                            for name in GEOMETRY_COLUMNS}) for i in rows}


# ----------------------------------------------------------------------------- schedule
@dataclass(frozen=True)
class WindowSchedule:
    """The graph's acquisition windows, integer ns since the Unix epoch.

    Window ``k`` covers sim time ``[epoch_ns + k t_acq_ns, epoch_ns + (k+1) t_acq_ns)``.  With
    ``period_windows > 0`` only the first ``n_runs`` windows of each test period are acquired
    (one Bell test per period); with 0 every window is.
    """

    epoch_ns: int
    t_acq_ns: int
    n_runs: int
    period_windows: int = 0

    @classmethod
    def from_values(cls, start_utc: str, t_acq_s: float, n_runs: int,
                    test_period_s: float) -> "WindowSchedule":
        """From the graph's ``time.start_utc``, ``bell.t_acq_s`` (s), ``bell.n_runs`` and
        ``link_emulator.test_period_s`` (s, 0: continuous)."""
        t_acq_ns = int(round(t_acq_s * NS_PER_S))
        pw = int(round(test_period_s * NS_PER_S / t_acq_ns)) if test_period_s > 0 else 0
        return cls(utc_to_unix_ns(start_utc), t_acq_ns, int(n_runs), pw)

    @property
    def t_acq_s(self) -> float:
        """Window length, seconds."""
        return self.t_acq_ns / NS_PER_S

    def start_ns(self, k: int) -> int:
        """Start of window ``k``, ns."""
        return self.epoch_ns + int(k) * self.t_acq_ns

    def end_ns(self, k: int) -> int:
        """End of window ``k`` (exclusive), ns."""
        return self.epoch_ns + (int(k) + 1) * self.t_acq_ns

    def index_of(self, t_ns: int) -> int:
        """Index of the window holding sim time ``t_ns`` (negative before the epoch)."""
        return (int(t_ns) - self.epoch_ns) // self.t_acq_ns

    def is_active(self, k: int) -> bool:
        """True when window ``k`` is acquired (the graph emulates and tests it)."""
        return k >= 0 and (self.period_windows == 0 or k % self.period_windows < self.n_runs)


# ----------------------------------------------------------------------------- the station
@dataclass(frozen=True)
class StationInfo:
    """What the registry needs of a station: position (deg, m), telescope and detectors.

    ``setting_probabilities``: one per angle, summing to 1 (uniform when empty).
    """

    id: str
    latitude_deg: float
    longitude_deg: float
    height_m: float
    telescope_radius_m: float
    detector_efficiency: float
    background_rate_hz: float
    dark_count_rate_hz: float
    elevation_mask_deg: float
    setting_angles_deg: tuple
    setting_probabilities: tuple = field(default=())

    def to_msg(self, source_node: str) -> GroundStation:
        """The GroundStation message of this station, hardware in the loop, clicks from
        ``source_node`` (a fully qualified node name)."""
        angles = [float(a) for a in self.setting_angles_deg]
        probs = [float(p) for p in self.setting_probabilities]
        if not probs and angles:
            probs = [1.0 / len(angles)] * len(angles)
        return GroundStation(
            id=self.id, latitude_deg=float(self.latitude_deg),
            longitude_deg=float(self.longitude_deg), height_m=float(self.height_m),
            telescope_radius_m=float(self.telescope_radius_m),
            detector_efficiency=float(self.detector_efficiency),
            background_rate_hz=float(self.background_rate_hz),
            dark_count_rate_hz=float(self.dark_count_rate_hz),
            elevation_mask_deg=float(self.elevation_mask_deg), setting_angles_deg=angles,
            setting_probabilities=probs, hardware_in_the_loop=True, source_node=source_node)


class Station:
    """One hardware-in-the-loop station on an rclpy ``node`` (its fully qualified name is the
    station's ``source_node``: the graph takes the station's clicks from that node only).

    Call :meth:`join` before publishing and :meth:`leave` at the end; the other calls spin
    ``node`` until their answer (each with a bound, ``timeout_s`` wall seconds). Spin the node
    with :meth:`spin_once` (one executor for the node's life: ``rclpy.spin_once(node)`` adds
    and removes the node each call, too slow for a window every millisecond of sim time).
    With ``per_link_topics`` the clicks go on each link's ``links/<link>/clicks/b`` instead of
    ``stations/<id>/clicks`` (the older contract, which the graph still takes).
    """

    def __init__(self, node, info: StationInfo, executor=None, per_link_topics: bool = False):
        self.node, self.info = node, info
        self.per_link_topics = per_link_topics
        self.executor = executor or rclpy.executors.SingleThreadedExecutor()
        self.executor.add_node(node)
        self.token = ""                      # the JOIN's; the LEAVE must carry it
        self.registered = False
        self.schedule: WindowSchedule | None = None
        self._register = node.create_client(RegisterGroundStation, SERVICE_REGISTER)
        self._summary = node.create_subscription(BellTestArray, TOPIC_BELL_TESTS,
                                                 lambda m: None, RELIABLE)
        self._pubs, self._seq, self._subs = {}, {}, []   # topic -> clicks publisher

    # --------------------------------------------------------------- waiting
    def spin_once(self, timeout_s: float = 0.1) -> None:
        """Run the node's callbacks that are ready (waiting at most ``timeout_s`` wall s)."""
        self.executor.spin_once(timeout_sec=timeout_s)

    def _spin_until(self, done, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return bool(done())

    def _asked(self, ask, timeout_s: float, what: str):
        """``(answer, times asked)`` to ``ask()`` (a call returning a future), asked again every
        :data:`ASK_AGAIN_S` until ``timeout_s``: a service drops its answer when the caller's
        reply reader is not matched yet (Fast DDS waits 100 ms for it), which a loaded machine
        or a new node's discovery can exceed. Only for questions asked twice harmlessly."""
        deadline = time.monotonic() + timeout_s
        futures = []
        while time.monotonic() < deadline:
            futures.append(ask())
            if self._spin_until(lambda: any(f.done() for f in futures),
                                min(ASK_AGAIN_S, deadline - time.monotonic())):
                return next(f for f in futures if f.done()).result(), len(futures)
        raise RuntimeError(f"{what}: no answer after {timeout_s:g} s "
                           f"(asked {len(futures)} times)")

    def wait_for_graph(self, timeout_s: float = 10.0) -> bool:
        """Wait until the graph's bell_test node is seen (its ``bell_tests`` topic): it has then
        had the time to discover this node's verdict readers. False after ``timeout_s``."""
        return self._spin_until(lambda: self._summary.get_publisher_count() > 0, timeout_s)

    # --------------------------------------------------------------- what the graph is
    def fetch_schedule(self, emulator: str = "link_emulator", ephemeris: str = "ephemeris",
                       timeout_s: float = 30.0) -> WindowSchedule:
        """The graph's :class:`WindowSchedule`, from its nodes' parameters (``bell.t_acq_s``,
        ``bell.n_runs``, ``link_emulator.test_period_s`` of ``emulator``; ``time.start_utc``
        of ``ephemeris``)."""
        values = {}
        for name, keys in ((emulator, ["bell.t_acq_s", "bell.n_runs",
                                       "link_emulator.test_period_s"]),
                           (ephemeris, ["time.start_utc"])):
            client = AsyncParameterClient(self.node, name)
            if not self._spin_until(lambda: client.services_are_ready(), timeout_s):
                raise RuntimeError(f"parameters of {name}: service not available after "
                                   f"{timeout_s:g} s")
            got, _ = self._asked(lambda: client.get_parameters(keys), timeout_s,
                                 f"parameters of {name}")
            for key, v in zip(keys, got.values):
                values[key] = parameter_value_to_python(v)
        self.schedule = WindowSchedule.from_values(
            values["time.start_utc"], values["bell.t_acq_s"], values["bell.n_runs"],
            values["link_emulator.test_period_s"])
        return self.schedule

    def satellites(self, timeout_s: float = 30.0) -> list:
        """The satellite ids of the graph's constellation, from one ``constellation/ephemeris``
        message."""
        got = []
        sub = self.node.create_subscription(
            Ephemeris, TOPIC_EPHEMERIS, lambda m: got.append([s.id for s in m.satellites]),
            RELIABLE)
        try:
            if not self._spin_until(lambda: bool(got), timeout_s):
                raise RuntimeError(f"no {self.node.resolve_topic_name(TOPIC_EPHEMERIS)} message "
                                   f"after {timeout_s:g} s")
        finally:
            self.node.destroy_subscription(sub)
        return got[0]

    def link_ids(self, satellite_ids) -> list:
        """This station's links, one per satellite."""
        return [link_id(s, self.info.id) for s in satellite_ids]

    # --------------------------------------------------------------- registry
    def _call(self, action, timeout_s: float):
        """The registry's answer to ``action`` with this node's station and :attr:`token`,
        asked again while unanswered (a JOIN's token is this station's own: the registry
        accepts its repeat); and the times asked."""
        if not self._register.wait_for_service(timeout_sec=timeout_s):
            raise RuntimeError(f"service {self.node.resolve_service_name(SERVICE_REGISTER)} not "
                               f"available after {timeout_s:g} s")
        req = RegisterGroundStation.Request(
            action=action, station=self.info.to_msg(self.node.get_fully_qualified_name()),
            token=self.token)
        return self._asked(lambda: self._register.call_async(req), timeout_s, "registration")

    def join(self, timeout_s: float = 30.0) -> str:
        """Register (JOIN) as hardware in the loop; the graph stops emulating this station's
        end and takes its clicks from this node. Returns the token (a secret drawn here, kept
        for :meth:`leave`); RuntimeError with the registry's reason if refused."""
        if not self.registered:
            self.token = secrets.token_hex(16)
        r, _ = self._call(RegisterGroundStation.Request.JOIN, timeout_s)
        if not r.accepted:
            raise RuntimeError(f"registration refused: {r.reason}")
        self.registered, self.token = True, r.token
        return r.token

    def leave(self, timeout_s: float = 30.0) -> str:
        """Leave the registry (LEAVE with the JOIN's token): "" when accepted, else the
        reason. A LEAVE asked again because its answer was lost finds the station gone:
        that is its own doing, and counts as accepted."""
        if not self.registered:
            return "not registered"
        r, asked = self._call(RegisterGroundStation.Request.LEAVE, timeout_s)
        gone = asked > 1 and not r.accepted and "is not registered" in r.reason
        self.registered = not (r.accepted or gone)
        return "" if r.accepted or gone else r.reason

    # --------------------------------------------------------------- inputs
    def watch_verdicts(self, link: str, callback):
        """Call ``callback(BellTest)`` for every verdict of ``link``, the last 1000 before
        the call included (:data:`VERDICTS`: bell_test holds them for a late reader). The
        link's own ``links/<link>/bell``: a click-mode link's (a hardware station's), or a
        count-mode link's with ``link_emulator.data_plane: per_link`` only; the station topic
        (:meth:`watch_station_verdicts`) has every link's."""
        sub = self.node.create_subscription(BellTest, topic_bell(link), callback, VERDICTS)
        self._subs.append(sub)
        return sub

    def watch_station_verdicts(self, callback):
        """Call ``callback(BellTest)`` for every verdict of this station's links, whatever
        satellite passes (``stations/<id>/bell``: one subscription, the last 1000 verdicts
        before the call included; ``m.link_id`` names the link)."""
        sub = self.node.create_subscription(BellTest, topic_station_bell(self.info.id),
                                            callback, VERDICTS)
        self._subs.append(sub)
        return sub

    def watch_passes(self, callback):
        """Call ``callback(StationPasses)`` with this station's passes (``stations/<id>/passes``):
        the satellites above its mask (rise sim time, elevation) and those that set, at every
        rise and set, the latest one first (transient local)."""
        sub = self.node.create_subscription(StationPasses, topic_station_passes(self.info.id),
                                            callback, LATCHED)
        self._subs.append(sub)
        return sub

    def watch_geometry(self, callback):
        """Call ``callback(stamp_ns, {link id: LinkGeometry})`` with this station's links of
        every ``links/geometry`` sample (range_m, elevation_rad, visible, light_time_s, ...):
        the rows of the columns whose end_b is this station.  The graph's samples hold only
        the visible links by default (``ephemeris.geometry_rows``), so a link of this
        station missing from a sample is below its mask then, and a sample with none of them
        gives ``{}``.  A message whose columns differ in length is skipped."""
        def on_geometry(msg):
            if not _columns_agree(msg):
                return
            st = msg.header.stamp
            callback(int(st.sec) * NS_PER_S + int(st.nanosec),
                     station_rows(msg, self.info.id, checked=True))
        sub = self.node.create_subscription(LinkGeometryArray, TOPIC_LINK_GEOMETRY, on_geometry,
                                            RELIABLE)
        self._subs.append(sub)
        return sub

    def watch_emulated_clicks(self, link: str, callback):
        """Call ``callback(DetectorClicks)`` with the clicks the graph's emulator draws for this
        station's end of ``link``, window by window (a stand-in for a telescope: they are
        entangled with the satellite end's; the graph publishes them only while read)."""
        sub = self.node.create_subscription(DetectorClicks, topic_emulated_clicks(link),
                                            callback, STREAM)
        self._subs.append(sub)
        return sub

    # --------------------------------------------------------------- output
    def publish_clicks(self, link: str, k: int, times_ps, setting, outcome,
                       light_time_s: float, light_time_rate: float) -> DetectorClicks:
        """Publish this station's clicks of window ``k`` of ``link`` (on
        ``stations/<id>/clicks``, the message naming ``link`` and end ``b``; on the link's
        ``clicks/b`` with ``per_link_topics``).

        ``times_ps``: int64 detection times, ps since the window's start, sorted; ``setting``:
        index into the station's ``setting_angles_deg`` per click; ``outcome``: +1/-1 per click;
        ``light_time_s`` (s) and ``light_time_rate`` (range rate / c) of the satellite-to-station
        light time at the window's start. Sequence numbers count this link's windows.
        """
        if self.schedule is None:
            raise RuntimeError("no window schedule: call fetch_schedule() first")
        topic = topic_clicks(link) if self.per_link_topics else topic_station_clicks(self.info.id)
        if topic not in self._pubs:
            self._pubs[topic] = self.node.create_publisher(DetectorClicks, topic, STREAM)
        seq = self._seq.get(link, 0)
        self._seq[link] = seq + 1
        t0, t1 = self.schedule.start_ns(k), self.schedule.end_ns(k)
        m = DetectorClicks()
        m.header.stamp.sec, m.header.stamp.nanosec = int(t1 // NS_PER_S), int(t1 % NS_PER_S)
        m.header.frame_id = self.info.id
        m.link_id, m.end = link, "b"
        m.window_start_ns, m.window_end_ns = t0, t1
        m.window_index, m.sequence = int(k), seq
        m.light_time_s, m.light_time_rate = float(light_time_s), float(light_time_rate)
        m.setting_angles_deg = [float(a) for a in self.info.setting_angles_deg]
        m.time_tags_ps = array.array("q", np.ascontiguousarray(times_ps, np.int64).tobytes())
        m.setting_index = array.array("B", np.ascontiguousarray(setting, np.uint8).tobytes())
        m.outcome = array.array("b", np.ascontiguousarray(outcome, np.int8).tobytes())
        self._pubs[topic].publish(m)
        return m
