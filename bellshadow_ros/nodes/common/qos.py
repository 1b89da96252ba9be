"""QoS profiles of the graph's topics, each chosen for what its data is."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["CLOCK", "DIAGNOSTICS", "LATCHED", "RELIABLE", "SERVICE", "STREAM", "TALLY",
           "VERDICTS"]

#: Data that must not be lost (ephemerides, geometry, tests, shadows): reliable, volatile.
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
#: State a late joiner needs at once (station registry, configuration): transient local.
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: A link emulator's window tally: only its newest matters, and a late joiner (a recorder that
#: starts after it) gets it at once: LATCHED's profile.
TALLY = LATCHED
#: /clock: only the newest value matters.
CLOCK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE)
#: Clicks, counts and Bell tests: reliable and keep-all, so a slow reader slows the writer down
#: instead of losing windows (a KEEP_LAST history drops bursts of windows under load).
STREAM = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
#: A link's Bell tests: reliable, and the last VERDICTS_DEPTH held for a reader that joins
#: late (a station's software started after the graph, or discovered after its first test
#: on a loaded machine, still gets every verdict since the start: a test every few sim
#: seconds a link, VERDICTS_DEPTH covers hours). A volatile reader is matched too.
VERDICTS_DEPTH = 1000
VERDICTS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=VERDICTS_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Services (registration, shadows on demand): a burst of requests is queued, not dropped (the
#: rclpy default keeps the last 10). A client that sends bursts needs a deep queue for its replies
#: too: ``create_client(..., qos_profile=SERVICE)``.
SERVICE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=4096,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
#: /diagnostics: the ROS default of a diagnostic publisher (keep last 10).
DIAGNOSTICS = 10
