"""A pass at click level, window by window: only one window's clicks exist at a time."""

from __future__ import annotations

from typing import Iterable

from .clicks import LinkState, simulate_window


def stream_windows(rng, link, t_acq_s, settings=None, source_rate_hz=1e7,
                   noise_a_hz=0.0, noise_b_hz=0.0, n_windows=None, t_start_s=0.0,
                   jitter_a_s=0.0, jitter_b_s=0.0, visibility=1.0, rotation_rad=0.0):
    """Yield successive :class:`Window` s of a pass, one at a time.

    ``link`` is either a callable ``link(t_s) -> LinkState`` evaluated at
    each window start ``t_start_s + k t_acq_s`` for ``k < n_windows``
    (``n_windows`` required), or an iterable of :class:`LinkState` (one per
    window; ``n_windows`` optionally truncates).  A ``LinkState``'s
    ``noise_*_hz`` / ``visibility``, when not None, override the defaults
    given here.  Only one window's clicks exist at a time: memory does not
    grow with the pass length.
    """
    if callable(link):
        if n_windows is None:
            raise ValueError("n_windows is required when link is a callable of time")
        states: Iterable = (link(t_start_s + k * t_acq_s) for k in range(int(n_windows)))
    else:
        states = link
    for k, st in enumerate(states):
        if n_windows is not None and k >= n_windows:
            break
        st = LinkState(*st) if not isinstance(st, LinkState) else st
        yield simulate_window(
            rng, st.eta_a, st.eta_b, t_acq_s, settings, source_rate_hz,
            noise_a_hz if st.noise_a_hz is None else st.noise_a_hz,
            noise_b_hz if st.noise_b_hz is None else st.noise_b_hz,
            t_start_s + k * t_acq_s, st.light_time_a_s, st.light_time_b_s,
            st.light_time_rate_a, st.light_time_rate_b, jitter_a_s, jitter_b_s,
            visibility if st.visibility is None else st.visibility, rotation_rad)
