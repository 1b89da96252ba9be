"""Reusable per-thread work arrays for the click-level hot paths (:mod:`.clicks`,
:mod:`.coincidence`): large temporaries without fresh memory, page faults included, each window.
"""

from __future__ import annotations

import threading

import numpy as np

_SCRATCH_MIN = 8192  # elements: smaller temporaries are cheap to allocate
_local = threading.local()


def scratch(key, n, dtype=np.int64):
    """A reusable (per thread) length-``n`` work array, or None when ``n`` is small.

    Large temporaries (a 10 ms window holds ~5e4 clicks: 400 kB of int64) would otherwise
    be fresh memory from the OS, page faults included, in every window.  Only for arrays
    that never leave the caller: the next call with the same ``key`` reuses them.
    """
    if key is None or n < _SCRATCH_MIN:
        return None
    bufs = getattr(_local, "bufs", None)
    if bufs is None:
        bufs = _local.bufs = {}
    buf = bufs.get(key)
    if buf is None or buf.size < n or buf.dtype != dtype:
        buf = bufs[key] = np.empty(max(n, int(1.25 * (0 if buf is None else buf.size))),
                                   dtype=dtype)
    return buf[:n]
