"""Topic and service names of the graph, each defined once."""

import re

__all__ = ["SERVICE_COMPUTE", "SERVICE_REGISTER", "TOPIC_BELL_TESTS", "TOPIC_CLOCK",
           "TOPIC_DIAGNOSTICS", "TOPIC_EPHEMERIS", "TOPIC_GROUND_STATIONS",
           "TOPIC_LINK_GEOMETRY", "PER_LINK_BELL", "topic_bell", "topic_clicks", "topic_counts",
           "topic_shadow"]

TOPIC_CLOCK = "/clock"
TOPIC_DIAGNOSTICS = "/diagnostics"
TOPIC_EPHEMERIS = "/constellation/ephemeris"
TOPIC_LINK_GEOMETRY = "/links/geometry"
TOPIC_GROUND_STATIONS = "/ground_stations"
SERVICE_REGISTER = "/ground_stations/register"
TOPIC_BELL_TESTS = "/bell_tests"
SERVICE_COMPUTE = "/shadows/compute"
#: A per-link BellTest topic (group 1: the link id).
PER_LINK_BELL = re.compile(r"^/links/([A-Za-z0-9_]+)/bell$")


def topic_clicks(link_id: str, end: str) -> str:
    """DetectorClicks of end ``a`` or ``b`` of a link."""
    return f"/links/{link_id}/clicks/{end}"


def topic_counts(link_id: str) -> str:
    """CoincidenceCounts of a link, one per window."""
    return f"/links/{link_id}/counts"


def topic_bell(link_id: str) -> str:
    """BellTest of a link, one per test."""
    return f"/links/{link_id}/bell"


def topic_shadow(scenario: str) -> str:
    """BellShadow messages of a scenario."""
    return f"/shadows/{scenario}"
