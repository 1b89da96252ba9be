"""Pairing the two click streams of a click-mode link, window by window.

Each end's stream arrives in window order (sequence numbers count its messages).  Window k is
paired once both ends have delivered it; a window whose missing end has already delivered a
later window will never be paired and is dropped, and so are the oldest pending windows past
``max_pending`` (memory stays bounded).  A window not later than the last one paired, or not
later than its own end's last one, is refused as coming from the past.
"""

from __future__ import annotations

from typing import NamedTuple

ENDS = ("a", "b")


class Delivered(NamedTuple):
    """What one end's window did to the link's pairing."""
    refused: str = ""              # why it was not used ("" when it was)
    restarted: bool = False        # this end's publisher restarted (sequence went back)
    lost: int = 0                  # this end's windows lost before it (sequence gap)
    pair: tuple | None = None      # (window index, {end: payload}) now complete
    dropped: tuple = ()            # (window index, ends held) given up unpaired, oldest first


class ClickPairing:
    """Pending windows of one click-mode link; feed each end's windows with :meth:`deliver`."""

    def __init__(self, max_pending: int = 2048):
        self.max_pending = int(max_pending)
        self.pending: dict = {}                 # window index -> {end: payload}
        self.last_seq = dict.fromkeys(ENDS)
        self.last_index = dict.fromkeys(ENDS)
        self.last_done = None                   # last window index paired
        self.lost = dict.fromkeys(ENDS, 0)

    def deliver(self, end: str, window_index: int, sequence: int, payload) -> Delivered:
        """Take end ``end``'s window ``window_index`` (its sequence number and payload)."""
        k = int(window_index)
        if self.last_done is not None and k <= self.last_done:
            return Delivered(refused=f"window from the past: window {k} already closed")
        if self.last_index[end] is not None and k <= self.last_index[end]:
            return Delivered(refused=f"window from the past: window {k} after window "
                                     f"{self.last_index[end]} of this end")
        if self.last_seq[end] is not None and \
                sequence - self.last_seq[end] > k - self.last_index[end]:
            return Delivered(refused=f"sequence {sequence} jumps further than window {k} "
                                     f"(after sequence {self.last_seq[end]}, window "
                                     f"{self.last_index[end]} of this end): more windows lost "
                                     "than windows passed")
        restarted = self.last_seq[end] is not None and sequence <= self.last_seq[end]
        if restarted:
            self.last_seq[end] = None
        lost = 0
        if self.last_seq[end] is not None and sequence > self.last_seq[end] + 1:
            lost = int(sequence - self.last_seq[end] - 1)
            self.lost[end] += lost
        self.last_seq[end] = int(sequence)
        slot = self.pending.setdefault(k, {})
        slot[end] = payload
        pair = None
        if len(slot) == len(ENDS):
            pair = (k, self.pending.pop(k))
        self.last_index[end] = k
        # no pending window was stale before this delivery: only this end's advance to k can
        # make one stale (a window before k lacking this end), and window k itself when the
        # other end is already past it
        stale = [i for i, sl in self.pending.items() if i < k and end not in sl]
        other = ENDS[1 - ENDS.index(end)]
        if k in self.pending and self.last_index[other] is not None \
                and self.last_index[other] > k:
            stale.append(k)
        if len(self.pending) > self.max_pending:
            stale += sorted(self.pending)[: len(self.pending) - self.max_pending]
        dropped = tuple((i, "".join(sorted(self.pending.pop(i)))) for i in sorted(set(stale)))
        return Delivered(restarted=restarted, lost=lost, pair=pair, dropped=dropped)

    def closed(self, window_index: int) -> None:
        """Mark window ``window_index`` as paired: no end may deliver it, or earlier, again."""
        k = int(window_index)
        self.last_done = k if self.last_done is None else max(self.last_done, k)
