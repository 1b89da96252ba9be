"""The registry's JOINs and LEAVEs and their tokens (core/graph/registration.py, no ROS)."""

import pytest

from bellshadow_ros.core.earth.stations import StationError, StationRegistry, station_from_dict
from bellshadow_ros.core.graph.registration import Registrations

TOKYO = station_from_dict({"id": "tokyo", "latitude_deg": 35.68, "longitude_deg": 139.65})
NYC = station_from_dict({"id": "nyc", "latitude_deg": 40.71, "longitude_deg": -74.01})
MINE = "0123456789abcdef" * 2


def registrations(max_stations=10):
    return Registrations(StationRegistry([NYC]), ["nyc"], max_stations,
                         new_token=lambda: "f" * 32)


def test_a_join_gets_a_token_and_only_it_removes_the_station():
    r = registrations()
    token, changed = r.join(TOKYO)
    assert (token, changed) == ("f" * 32, True) and "tokyo" in r.registry
    with pytest.raises(StationError, match="already registered"):
        r.join(TOKYO)                      # no token of its own: a repeat is refused
    with pytest.raises(StationError, match="does not match the token"):
        r.leave("tokyo", "e" * 32)
    with pytest.raises(StationError, match="is configured"):
        r.leave("nyc", "f" * 32)
    r.leave("tokyo", token)
    assert "tokyo" not in r.registry
    with pytest.raises(StationError, match="is not registered"):
        r.leave("tokyo", token)


def test_a_join_repeated_with_its_own_token_is_accepted_and_changes_nothing():
    r = registrations()
    assert r.join(TOKYO, MINE) == (MINE, True)
    version = r.registry.version
    assert r.join(TOKYO, MINE) == (MINE, False)          # its answer was lost: asked again
    assert r.registry.version == version
    with pytest.raises(StationError, match="already registered"):
        r.join(TOKYO, "a" * 32)                           # another registrant's token
    moved = station_from_dict({"id": "tokyo", "latitude_deg": 36.0, "longitude_deg": 139.65})
    with pytest.raises(StationError, match="other values"):
        r.join(moved, MINE)
    r.leave("tokyo", MINE)
    assert r.join(moved, MINE) == (MINE, True)


@pytest.mark.parametrize("token", ["short", "A" * 32, "g" * 32, "0" * 129, "0" * 31 + "\n"])
def test_a_joins_own_token_must_be_32_to_128_lowercase_hex_digits(token):
    with pytest.raises(StationError, match="32 to 128 lowercase hex"):
        registrations().join(TOKYO, token)


def test_the_registry_holds_at_most_its_limit():
    r = registrations(max_stations=1)
    with pytest.raises(StationError, match="full"):
        r.join(TOKYO)
