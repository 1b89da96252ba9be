"""What the live node graph computes, without ROS: the ephemeris model and link geometry, the
window schedule and its generators, the link plan, each window's link state and physics, and
the state machines that assemble Bell tests and pair click streams.

Everything a node decides about a window is computed here, so a batch run (or a test)
reproduces any window of the live graph on its own.  The names below are this package's
public API; each is defined in one of its modules.
"""

from .assembly import Added, LinkTestAssembly
from .clock import Publications, SimClock
from .ephemeris import EphemerisModel, satellites_from_config
from .link_state import (
    GeometryHistory,
    LinkSample,
    SunBackgrounds,
    WindowLink,
    interpolate_sample,
    window_budget,
)
from .links import KIND_SPACE_GROUND, KIND_SPACE_SPACE, LinkModel, LinkSet, link_id
from .pairing import ClickPairing, Delivered
from .plan import (
    MODE_CLICK,
    MODE_COUNT,
    LinkPlanner,
    LinkSpec,
    link_settings,
    parse_pairs,
    plan_links,
    settings_for,
)
from .schedule import (
    STREAM_COINCIDE,
    STREAM_EMIT,
    WindowSchedule,
    epoch_ns_from_config,
    schedule_from_config,
    stable_hash,
    window_rng,
)
from .window import (
    CountWindow,
    PhysicsParams,
    click_window,
    coincide_window,
    count_window,
    expected_accidentals,
)

__all__ = [
    "Added", "ClickPairing", "CountWindow", "Delivered", "EphemerisModel", "GeometryHistory",
    "KIND_SPACE_GROUND", "KIND_SPACE_SPACE", "LinkModel", "LinkPlanner", "LinkSample",
    "LinkSet", "LinkSpec", "LinkTestAssembly", "MODE_CLICK", "MODE_COUNT", "PhysicsParams",
    "Publications", "SimClock",
    "STREAM_COINCIDE", "STREAM_EMIT", "WindowLink", "WindowSchedule", "click_window",
    "coincide_window", "count_window", "epoch_ns_from_config", "expected_accidentals",
    "interpolate_sample", "link_id", "link_settings", "parse_pairs", "plan_links",
    "satellites_from_config", "schedule_from_config", "settings_for", "stable_hash",
    "window_budget", "window_rng", "SunBackgrounds",
]
