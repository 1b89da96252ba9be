"""Conversions and checks of the per-window messages: DetectorClicks, CoincidenceCounts, BellTest.

Array fields are filled through ``array.array`` (one memory copy, no per-element checks) and
read back with ``numpy.frombuffer`` (no copy). Every check of a received message lives in
:func:`check_clicks` / :func:`check_counts`: they return a reason string for a refusal, or "".
"""

from __future__ import annotations

import array
import math

import numpy as np

from bellshadow_msgs.msg import BellTest as BellTestMsg
from bellshadow_msgs.msg import CoincidenceCounts, DetectorClicks

from ...core.physics.bell import Settings
from .convert import time_msg


def _arr(code: str, values: np.ndarray) -> array.array:
    a = array.array(code)
    a.frombytes(np.ascontiguousarray(values).tobytes())
    return a


def clicks_msg(link_id, end, frame_id, start_ns, end_ns, window_index, sequence, light_time_s,
               light_time_rate, angles_deg, times_ps, setting, outcome) -> DetectorClicks:
    m = DetectorClicks()
    m.header.stamp = time_msg(end_ns)
    m.header.frame_id = frame_id
    m.link_id, m.end = link_id, end
    m.window_start_ns, m.window_end_ns = int(start_ns), int(end_ns)
    m.window_index, m.sequence = int(window_index), int(sequence)
    m.light_time_s, m.light_time_rate = float(light_time_s), float(light_time_rate)
    m.setting_angles_deg = [float(a) for a in angles_deg]
    m.time_tags_ps = _arr("q", np.asarray(times_ps, dtype=np.int64))
    m.setting_index = _arr("B", np.asarray(setting, dtype=np.uint8))
    m.outcome = _arr("b", np.asarray(outcome, dtype=np.int8))
    return m


def clicks_arrays(m: DetectorClicks):
    """``(times_ps int64, setting uint8, outcome int8)`` views of a DetectorClicks message."""
    return (np.frombuffer(m.time_tags_ps, dtype=np.int64) if len(m.time_tags_ps) else
            np.empty(0, np.int64),
            np.frombuffer(m.setting_index, dtype=np.uint8) if len(m.setting_index) else
            np.empty(0, np.uint8),
            np.frombuffer(m.outcome, dtype=np.int8) if len(m.outcome) else np.empty(0, np.int8))


def _check_window(m, link_id, t_acq_ns, epoch_ns):
    if m.link_id != link_id:
        return f"link_id {m.link_id!r} does not match the topic's link {link_id!r}"
    if m.window_end_ns - m.window_start_ns != t_acq_ns:
        return (f"window [{m.window_start_ns}, {m.window_end_ns}) ns is not one acquisition "
                f"window of {t_acq_ns} ns")
    if m.window_start_ns != epoch_ns + int(m.window_index) * t_acq_ns:
        return (f"window_start_ns {m.window_start_ns} does not match window_index "
                f"{m.window_index} of the schedule (epoch {epoch_ns} ns, t_acq {t_acq_ns} ns)")
    return ""


def check_clicks(m: DetectorClicks, link_id: str, end: str, n_settings: int, t_acq_ns: int,
                 epoch_ns: int, max_clicks: int) -> str:
    """Why a DetectorClicks message cannot be used ("" when it can)."""
    n = (len(m.time_tags_ps), len(m.setting_index), len(m.outcome))
    if max(n) > max_clicks:
        return f"{max(n)} entries in one window, more than max_clicks_per_window={max_clicks}"
    if m.end != end:
        return f"end {m.end!r} does not match the topic's end {end!r}"
    why = _check_window(m, link_id, t_acq_ns, epoch_ns)
    if why:
        return why
    if not (n[0] == n[1] == n[2]):
        return (f"array lengths differ: time_tags_ps {n[0]}, setting_index {n[1]}, "
                f"outcome {n[2]}")
    for name in ("light_time_s", "light_time_rate"):
        v = getattr(m, name)
        if not math.isfinite(v):
            return f"{name} is {v!r}, not a finite number"
    if m.light_time_s < 0 or abs(m.light_time_rate) >= 1:
        return "light_time_s must be >= 0 and |light_time_rate| < 1"
    if len(m.setting_angles_deg) != n_settings:
        return (f"setting_angles_deg has {len(m.setting_angles_deg)} angles, the link's end "
                f"{end} has {n_settings}")
    t, s, o = clicks_arrays(m)
    if t.size:
        if t[0] < 0:
            return f"negative time tag {int(t.min())} ps"
        if t.size > 1 and (np.diff(t) < 0).any():
            i = int(np.flatnonzero(np.diff(t) < 0)[0])
            return f"time_tags_ps not sorted at index {i + 1} ({int(t[i])} > {int(t[i + 1])})"
        if int(s.max()) >= n_settings:
            return f"setting_index {int(s.max())} out of range for {n_settings} settings"
        if not (np.abs(o.astype(np.int16)) == 1).all():
            return "outcome must be +1 or -1"
    return ""


def counts_msg(link_id, scenario, source, start_ns, end_ns, window_index, sequence, settings,
               table, singles_a, singles_b, accidentals_expected,
               coincidence_window_s) -> CoincidenceCounts:
    m = CoincidenceCounts()
    m.header.stamp = time_msg(end_ns)
    m.link_id, m.scenario, m.source = link_id, scenario, source
    m.window_start_ns, m.window_end_ns = int(start_ns), int(end_ns)
    m.window_index, m.sequence = int(window_index), int(sequence)
    m.n_settings_a, m.n_settings_b = settings.n_a, settings.n_b
    m.setting_angles_a_deg = list(settings.angles_a_deg)
    m.setting_angles_b_deg = list(settings.angles_b_deg)
    m.chsh_a = _arr("B", np.asarray(settings.chsh_a, dtype=np.uint8))
    m.chsh_b = _arr("B", np.asarray(settings.chsh_b, dtype=np.uint8))
    m.key_a = _arr("B", np.asarray(settings.key_a, dtype=np.uint8))
    m.key_b = _arr("B", np.asarray(settings.key_b, dtype=np.uint8))
    m.counts = counts_array(table)
    m.singles_a, m.singles_b = int(singles_a), int(singles_b)
    m.accidentals_expected = float(accidentals_expected)
    m.coincidence_window_s = float(coincidence_window_s)
    return m


def counts_array(table) -> array.array:
    """The ``counts`` field of a CoincidenceCounts message from a table (nA, nB, 2, 2)."""
    return _arr("I", np.asarray(table, dtype=np.uint32).ravel())


def check_counts(m: CoincidenceCounts, link_id: str, t_acq_ns: int, epoch_ns: int,
                 max_entries: int) -> str:
    """Why a CoincidenceCounts message cannot be used ("" when it can)."""
    if len(m.counts) > max_entries:
        return (f"{len(m.counts)} counts in one window, more than "
                f"max_clicks_per_window={max_entries}")
    why = _check_window(m, link_id, t_acq_ns, epoch_ns)
    if why:
        return why
    na, nb = m.n_settings_a, m.n_settings_b
    if na < 1 or nb < 1:
        return "n_settings_a and n_settings_b must be >= 1"
    if len(m.counts) != na * nb * 4:
        return (f"counts has {len(m.counts)} entries, "
                f"n_settings_a * n_settings_b * 4 = {na * nb * 4}")
    if len(m.setting_angles_a_deg) != na or len(m.setting_angles_b_deg) != nb:
        return "setting_angles_a_deg / setting_angles_b_deg lengths differ from n_settings_a/b"
    angles = list(m.setting_angles_a_deg) + list(m.setting_angles_b_deg)
    if not all(math.isfinite(a) for a in angles):
        return "setting angles must be finite numbers"
    if len(m.chsh_a) != 2 or len(m.chsh_b) != 2 or max(m.chsh_a) >= na or max(m.chsh_b) >= nb:
        return "chsh_a / chsh_b must be two setting indices each"
    if len(m.key_a) != len(m.key_b) or any(i >= na for i in m.key_a) or any(
            j >= nb for j in m.key_b):
        return "key_a / key_b out of range"
    if not math.isfinite(m.accidentals_expected) or not math.isfinite(m.coincidence_window_s):
        return "accidentals_expected / coincidence_window_s must be finite"
    return ""


def counts_table(m: CoincidenceCounts) -> np.ndarray:
    return np.frombuffer(m.counts, dtype=np.uint32).astype(np.int64).reshape(
        m.n_settings_a, m.n_settings_b, 2, 2)


def settings_of_counts(m: CoincidenceCounts) -> Settings:
    """The analyser settings a CoincidenceCounts message declares (ValueError if inconsistent)."""
    return Settings(angles_a_deg=tuple(m.setting_angles_a_deg),
                    angles_b_deg=tuple(m.setting_angles_b_deg),
                    chsh_a=tuple(m.chsh_a), chsh_b=tuple(m.chsh_b),
                    key_a=tuple(m.key_a), key_b=tuple(m.key_b))


def bell_msg(link_id, scenario, source, result, first, last, windows_lost, t_acq_s) -> BellTestMsg:
    """BellTest message of a :class:`bell.BellTest` (scalar) over runs ``first``..``last``
    (CoincidenceCounts of the first and last run)."""
    m = BellTestMsg()
    m.header.stamp = time_msg(last.window_end_ns)
    m.link_id, m.scenario, m.source = link_id, scenario, source
    m.n_runs = int(result.n_runs)
    m.n_undefined_runs = int(result.n_undefined)
    m.first_window_index, m.last_window_index = int(first.window_index), int(last.window_index)
    m.first_sequence, m.last_sequence = int(first.sequence), int(last.sequence)
    m.window_start_ns = int(first.window_start_ns)
    m.t_acq_s = float(t_acq_s)
    m.s_per_run = [float(x) for x in np.asarray(result.s).ravel()]
    m.s_mean = float(result.s_mean)
    m.s_sigma = float(result.s_sigma)
    m.n_sigma = float(result.n_sigma)
    m.passed = bool(result.passed)
    m.qber = float(result.qber)
    m.n_key = int(result.n_key)
    m.coincidence_rate_hz = float(result.coincidence_rate_hz)
    m.windows_lost = int(windows_lost)
    return m
