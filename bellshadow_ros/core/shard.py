"""Shards: N processes of one node kind, each owning a disjoint share of the satellites.

A shard ``k/N`` (1 <= k <= N) owns the satellites at positions k-1, k-1+N, k-1+2N, ... of the
configured constellation (the config's order, the same on every host), and with them every link
whose first id part is one of them (``<sat>__<station>``, ``<sat>__<a>__<b>``). Every random
draw is derived from (seed, link, window) or (seed, scenario, instant, satellite), so the union
of the N shards' outputs is the single-process output, window by window.

Shard ``k/N`` of node ``name`` runs as ``<name>_shard<k>of<N>`` (:func:`shard_node_name`); a
stream's source check (``nodes/common/sources.py``) accepts one such node of the source's
family per topic. ``1/1`` is the unsharded node with its plain name.
"""

from __future__ import annotations

import hashlib
import re

_TEXT = re.compile(r"^\s*(\d{1,4})\s*/\s*(\d{1,4})\s*$")
_SUFFIX = re.compile(r"_shard(\d{1,4})of(\d{1,4})$")
#: The node kinds that run as shards (the rest are one per graph).
SHARDED_NODES = ("link_emulator", "coincidence", "bell_test", "shadow")
#: Nodes that run once for the whole graph but are told its split (``shard: k/N``): the clock
#: owner waits for every shard, the recorder reads every shard's batch topics.
SPLIT_AWARE_NODES = ("ephemeris", "rerun_recorder")


def stable_hash(text: str) -> int:
    """A 64-bit hash of ``text`` that is the same in every process and Python version (the
    seeds of per-link and per-satellite generators)."""
    return int.from_bytes(hashlib.blake2b(text.encode("utf-8"), digest_size=8).digest(), "little")


class Shard:
    """Shard ``index`` of ``count`` (1-based); immutable, equal and hashed by value.

    A plain class, not a dataclass: the config keeps it as the typed value of its ``shard``
    key (pydantic would dump a dataclass to a dict)."""

    __slots__ = ("index", "count")

    def __init__(self, index: int = 1, count: int = 1):
        object.__setattr__(self, "index", int(index))
        object.__setattr__(self, "count", int(count))

    def __setattr__(self, name, value):
        raise AttributeError(f"Shard is immutable (tried to set {name})")

    def __eq__(self, other) -> bool:
        return isinstance(other, Shard) and (self.index, self.count) == (other.index,
                                                                          other.count)

    def __hash__(self) -> int:
        return hash((self.index, self.count))

    def __repr__(self) -> str:
        return f"Shard(index={self.index}, count={self.count})"

    def __reduce__(self):
        return (Shard, (self.index, self.count))

    @classmethod
    def parse(cls, text, key: str = "shard") -> "Shard":
        """``"k/N"`` -> ``Shard(k, N)`` (a Shard as it is); ``ValueError`` naming ``key`` for
        anything else."""
        if isinstance(text, Shard):
            return text
        m = _TEXT.match(str(text)) if isinstance(text, str) else None
        if m is None:
            raise ValueError(f"{key}: {str(text)[:40]!r} is not k/N (for example 1/2)")
        k, n = int(m.group(1)), int(m.group(2))
        if not 1 <= k <= n:
            raise ValueError(f"{key}: {text.strip()!r}: k must be 1..N")
        return cls(k, n)

    def __str__(self) -> str:
        return f"{self.index}/{self.count}"

    @property
    def whole(self) -> bool:
        """True for ``1/1``: the node owns everything."""
        return self.count == 1

    def siblings(self) -> list:
        """Every shard of the split this one is of, ``1/N`` to ``N/N`` (``[1/1]`` whole)."""
        return [Shard(k, self.count) for k in range(1, self.count + 1)]

    def satellites(self, constellation_ids) -> list:
        """The ids of ``constellation_ids`` (the configured order) this shard owns."""
        return [s for i, s in enumerate(constellation_ids)
                if i % self.count == self.index - 1]


#: The whole: one process owns every satellite.
WHOLE = Shard()


def shard_node_name(name: str, shard: Shard) -> str:
    """``link_emulator`` + 2/3 -> ``link_emulator_shard2of3``; the plain name for 1/1."""
    return name if shard.whole else f"{name}_shard{shard.index}of{shard.count}"


def base_node_name(name: str) -> str:
    """The node kind of a (fully qualified) node name: ``/bs1/bell_test_shard1of2`` ->
    ``/bs1/bell_test``; other names as they are."""
    return _SUFFIX.sub("", name)


def is_shard_of(name: str, base: str) -> bool:
    """True when ``name`` is ``base`` or one of its shards (``base_shard<k>of<N>``)."""
    return name == base or (_SUFFIX.search(name) is not None and base_node_name(name) == base)
