"""The live registry's JOINs and LEAVEs and the tokens that guard a LEAVE (no rclpy).

A JOIN returns a token; only a LEAVE that carries it removes the station. A registrant may
bring its own token (32 to 128 lowercase hex digits, a secret it drew): then a JOIN repeated
with the same token and the same station is accepted again and changes nothing, so a
registrant whose answer was lost (a service drops a reply whose reader has not matched yet)
can ask again. Without a token of its own, the registry draws one and a repeated JOIN is
refused as the id already registered.
"""

from __future__ import annotations

import hmac
import re
import secrets

from ..earth.stations import GroundStation, StationError, StationRegistry

#: A registrant's own token: lowercase hex digits (``secrets.token_hex(16)`` gives 32).
TOKEN = re.compile(r"[0-9a-f]{32,128}")


def _same(a: str, b: str) -> bool:
    return hmac.compare_digest(a.encode("utf-8", "replace"), b.encode("utf-8", "replace"))


class Registrations:
    """JOIN and LEAVE on ``registry``; the ``configured`` ids (the config's stations) cannot
    be removed; at most ``max_stations`` stations in all."""

    def __init__(self, registry: StationRegistry, configured, max_stations: int,
                 new_token=lambda: secrets.token_hex(16)):
        self.registry = registry
        self.configured = set(configured)
        self.max_stations = int(max_stations)
        self._new_token = new_token
        self._tokens: dict[str, str] = {}     # registered id -> the token of its JOIN

    def join(self, station: GroundStation, token: str = "") -> tuple[str, bool]:
        """``(token, changed)``: the token a LEAVE of ``station`` must carry, and whether the
        registry changed (False for a repeat of an accepted JOIN). StationError if refused."""
        if token and not TOKEN.fullmatch(token):
            raise StationError("token", "a JOIN's own token is 32 to 128 lowercase hex digits")
        sid = station.id
        known = self._tokens.get(sid)
        if known is not None and token and _same(token, known):
            if self.registry.get(sid) != station:
                raise StationError("id", f"station {sid!r} is registered with this token and "
                                         "other values: LEAVE it first to change them")
            return known, False
        if len(self.registry) >= self.max_stations:
            raise StationError("id", f"the registry is full ({self.max_stations} stations)")
        self.registry.join(station)              # StationError if the id is taken
        self._tokens[sid] = token or self._new_token()
        return self._tokens[sid], True

    def leave(self, station_id: str, token: str) -> None:
        """Remove a registered station; StationError unless ``token`` is its JOIN's."""
        if station_id in self.configured:
            raise StationError("id", f"station {station_id[:64]!r} is configured: a "
                                     "registration cannot remove it")
        if station_id not in self._tokens:
            raise StationError("id", f"station {station_id[:64]!r} is not registered")
        if not _same(token, self._tokens[station_id]):
            raise StationError("token", f"does not match the token of station "
                                        f"{station_id[:64]!r}'s JOIN: only its registrant "
                                        "can remove it")
        self.registry.leave(station_id)
        del self._tokens[station_id]
