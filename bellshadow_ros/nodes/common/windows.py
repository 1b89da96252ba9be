"""Conversions and checks of the per-window messages (DetectorClicks, CoincidenceCounts,
BellTest) and of their batches (DetectorClicksBatch, CoincidenceCountsBatch: n consecutive
windows in flat primitive arrays, ``link_emulator.click_batch_windows``).

Array fields are filled through ``array.array`` (one memory copy, no per-element checks) and
read back with ``numpy.frombuffer`` (no copy). Every check of a received message lives in
:func:`check_clicks` / :func:`check_counts` / :func:`check_clicks_batch` /
:func:`check_counts_batch`: they return a reason string for a refusal, or "". A checked batch
unpacks into per-window views (:class:`ClickWindow`, :class:`CountsWindow`) that the nodes
treat exactly as the per-window messages.
"""

from __future__ import annotations

import array
import math
from typing import NamedTuple

import numpy as np

from bellshadow_msgs.msg import BellTest as BellTestMsg
from bellshadow_msgs.msg import (
    CoincidenceCounts,
    CoincidenceCountsBatch,
    DetectorClicks,
    DetectorClicksBatch,
)

from ...core.physics.bell import Settings
from .convert import time_msg


def _set_settings(m, settings) -> None:
    """The settings fields a CoincidenceCounts and a CoincidenceCountsBatch share."""
    m.n_settings_a, m.n_settings_b = settings.n_a, settings.n_b
    m.setting_angles_a_deg = list(settings.angles_a_deg)
    m.setting_angles_b_deg = list(settings.angles_b_deg)
    m.chsh_a = _arr("B", np.asarray(settings.chsh_a, dtype=np.uint8))
    m.chsh_b = _arr("B", np.asarray(settings.chsh_b, dtype=np.uint8))
    m.key_a = _arr("B", np.asarray(settings.key_a, dtype=np.uint8))
    m.key_b = _arr("B", np.asarray(settings.key_b, dtype=np.uint8))


def _arr(code: str, values: np.ndarray) -> array.array:
    a = array.array(code)
    a.frombytes(memoryview(np.ascontiguousarray(values)).cast("B"))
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


def _np(values, dtype) -> np.ndarray:
    """A numpy view of a primitive array field (an empty array for an empty field)."""
    return np.frombuffer(values, dtype=dtype) if len(values) else np.empty(0, dtype)


def clicks_arrays(m: DetectorClicks):
    """``(times_ps int64, setting uint8, outcome int8)`` views of a DetectorClicks message."""
    return (_np(m.time_tags_ps, np.int64), _np(m.setting_index, np.uint8),
            _np(m.outcome, np.int8))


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
    return _check_clicks(m, n_settings, end, max_clicks, batch=False)


def counts_msg(link_id, scenario, source, start_ns, end_ns, window_index, sequence, settings,
               table, singles_a, singles_b, accidentals_expected,
               coincidence_window_s) -> CoincidenceCounts:
    m = CoincidenceCounts()
    m.header.stamp = time_msg(end_ns)
    m.link_id, m.scenario, m.source = link_id, scenario, source
    m.window_start_ns, m.window_end_ns = int(start_ns), int(end_ns)
    m.window_index, m.sequence = int(window_index), int(sequence)
    _set_settings(m, settings)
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
    why = _check_settings_fields(m)
    if why:
        return why
    if not math.isfinite(m.accidentals_expected) or not math.isfinite(m.coincidence_window_s):
        return "accidentals_expected / coincidence_window_s must be finite"
    return ""


def _check_settings_fields(m) -> str:
    """The settings fields of a CoincidenceCounts or CoincidenceCountsBatch."""
    na, nb = m.n_settings_a, m.n_settings_b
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


# ----------------------------------------------------------------------------- batches
class ClickWindow(NamedTuple):
    """One window of a DetectorClicksBatch, with the fields of a DetectorClicks message."""
    link_id: str
    end: str
    window_start_ns: int
    window_end_ns: int
    window_index: int
    sequence: int
    light_time_s: float
    light_time_rate: float
    time_tags_ps: np.ndarray
    setting_index: np.ndarray
    outcome: np.ndarray


class CountsWindow(NamedTuple):
    """One window of a CoincidenceCountsBatch, with the fields of a CoincidenceCounts message
    that a Bell test reads."""
    link_id: str
    scenario: str
    source: str
    window_start_ns: int
    window_end_ns: int
    window_index: int
    sequence: int
    singles_a: int
    singles_b: int
    accidentals_expected: float


def clicks_batch_msg(link_id, end, frame_id, starts_ns, ends_ns, window_indices, sequences,
                     light_times_s, light_time_rates, angles_deg, clicks) -> DetectorClicksBatch:
    """DetectorClicksBatch of consecutive windows; ``clicks``: per window
    ``(times_ps, setting, outcome)``."""
    m = DetectorClicksBatch()
    m.header.stamp = time_msg(ends_ns[-1])
    m.header.frame_id = frame_id
    m.link_id, m.end = link_id, end
    m.window_start_ns = _arr("q", np.asarray(starts_ns, dtype=np.int64))
    m.window_end_ns = _arr("q", np.asarray(ends_ns, dtype=np.int64))
    m.window_index = _arr("Q", np.asarray(window_indices, dtype=np.uint64))
    m.sequence = _arr("Q", np.asarray(sequences, dtype=np.uint64))
    m.light_time_s = _arr("d", np.asarray(light_times_s, dtype=np.float64))
    m.light_time_rate = _arr("d", np.asarray(light_time_rates, dtype=np.float64))
    m.setting_angles_deg = [float(a) for a in angles_deg]
    sizes = [len(c[0]) for c in clicks]
    m.click_offsets = _arr("I", np.concatenate(([0], np.cumsum(sizes))).astype(np.uint32))
    m.time_tags_ps = _arr("q", np.concatenate([np.asarray(c[0], np.int64) for c in clicks]))
    m.setting_index = _arr("B", np.concatenate([np.asarray(c[1], np.uint8) for c in clicks]))
    m.outcome = _arr("b", np.concatenate([np.asarray(c[2], np.int8) for c in clicks]))
    return m


def _check_batch_windows(m, t_acq_ns: int, epoch_ns: int, max_windows: int,
                         per_window: tuple) -> str:
    """The per-window fields of a batch: lengths, consecutive windows and sequence numbers,
    each window one acquisition window of the schedule."""
    n = len(m.window_index)
    if n < 1:
        return "window_index is empty: a batch holds at least one window"
    if n > max_windows:
        return (f"window_index has {n} windows, more than "
                f"link_emulator.click_batch_windows={max_windows}")
    for name in ("window_start_ns", "window_end_ns", "sequence", *per_window):
        if len(getattr(m, name)) != n:
            return f"{name} has {len(getattr(m, name))} entries, window_index has {n}"
    idx = _np(m.window_index, np.uint64)
    seq = _np(m.sequence, np.uint64)
    for name, v in (("window_index", idx), ("sequence", seq)):
        steps = v[1:] - v[:-1]              # uint64: a step back wraps to a huge number
        if (steps != 1).any():
            i = int(np.flatnonzero(steps != 1)[0]) + 1
            return (f"{name} not consecutive at entry {i} ({int(v[i - 1])} then {int(v[i])})")
    k0, k1 = int(idx[0]), int(idx.max())
    if epoch_ns + (k1 + 1) * t_acq_ns >= 2**63 or int(seq.max()) >= 2**63:
        return f"window_index {k1} / sequence {int(seq.max())} beyond the schedule's range"
    starts, ends = _np(m.window_start_ns, np.int64), _np(m.window_end_ns, np.int64)
    want = epoch_ns + k0 * t_acq_ns + np.arange(n, dtype=np.int64) * t_acq_ns
    if (starts != want).any():
        i = int(np.flatnonzero(starts != want)[0])
        return (f"window_start_ns[{i}] {int(starts[i])} does not match window_index "
                f"{int(idx[i])} of the schedule (epoch {epoch_ns} ns, t_acq {t_acq_ns} ns)")
    if (ends != want + t_acq_ns).any():
        i = int(np.flatnonzero(ends != want + t_acq_ns)[0])
        return (f"window_end_ns[{i}] {int(ends[i])}: window [{int(starts[i])}, {int(ends[i])}) "
                f"ns is not one acquisition window of {t_acq_ns} ns")
    return ""


def check_clicks_batch(m: DetectorClicksBatch, link_id: str, end: str, n_settings: int,
                       t_acq_ns: int, epoch_ns: int, max_clicks: int, max_windows: int) -> str:
    """Why a DetectorClicksBatch cannot be used ("" when it can): every check of
    :func:`check_clicks` on each window, and the batch's own (lengths, offsets, consecutive
    windows, at most ``max_windows`` of them)."""
    if m.link_id != link_id:
        return f"link_id {m.link_id!r} does not match the topic's link {link_id!r}"
    if m.end != end:
        return f"end {m.end!r} does not match the topic's end {end!r}"
    why = _check_batch_windows(m, t_acq_ns, epoch_ns, max_windows,
                               ("light_time_s", "light_time_rate"))
    if why:
        return why
    return _check_clicks(m, n_settings, end, max_clicks, batch=True)


def _check_clicks(m, n_settings: int, end: str, max_clicks: int, batch: bool) -> str:
    """The click checks, one implementation for a DetectorClicks (``batch`` False: one window)
    and a DetectorClicksBatch (its click offsets too): equal array lengths, finite light
    times, the end's number of angles, time tags >= 0 and sorted within each window, setting
    indices in range, outcomes +1 or -1."""
    nt = (len(m.time_tags_ps), len(m.setting_index), len(m.outcome))
    if not (nt[0] == nt[1] == nt[2]):
        return (f"array lengths differ: time_tags_ps {nt[0]}, setting_index {nt[1]}, "
                f"outcome {nt[2]}")
    off = np.array([0, nt[0]], np.int64)
    if batch:
        n = len(m.window_index)
        if len(m.click_offsets) != n + 1:
            return f"click_offsets has {len(m.click_offsets)} entries, not n + 1 = {n + 1}"
        off = _np(m.click_offsets, np.uint32).astype(np.int64)
        sizes = np.diff(off)
        if off[0] != 0:
            return f"click_offsets[0] is {int(off[0])}, not 0"
        if (sizes < 0).any():
            i = int(np.flatnonzero(sizes < 0)[0]) + 1
            return f"click_offsets not monotone at entry {i} ({int(off[i - 1])} > {int(off[i])})"
        if off[-1] != nt[0]:
            return f"click_offsets[{n}] is {int(off[-1])}, not len(time_tags_ps) = {nt[0]}"
        if int(sizes.max()) > max_clicks:
            i = int(np.argmax(sizes))
            return (f"click_offsets: {int(sizes[i])} clicks in window entry {i}, more than "
                    f"max_clicks_per_window={max_clicks}")
    lt = _np(m.light_time_s, np.float64) if batch else np.array([m.light_time_s], np.float64)
    lr = (_np(m.light_time_rate, np.float64) if batch else
          np.array([m.light_time_rate], np.float64))
    if not (np.isfinite(lt).all() and np.isfinite(lr).all()):
        if batch:
            return "light_time_s / light_time_rate must be finite numbers"
        name = "light_time_s" if not math.isfinite(m.light_time_s) else "light_time_rate"
        return f"{name} is {getattr(m, name)!r}, not a finite number"
    if (lt < 0).any() or (np.abs(lr) >= 1).any():
        return "light_time_s must be >= 0 and |light_time_rate| < 1"
    if len(m.setting_angles_deg) != n_settings:
        return (f"setting_angles_deg has {len(m.setting_angles_deg)} angles, the link's end "
                f"{end} has {n_settings}")
    t, s, o = clicks_arrays(m)
    if t.size:
        if int(t.min() if batch else t[0]) < 0:      # one window: sorted, or refused below
            return f"{'time_tags_ps: ' if batch else ''}negative time tag {int(t.min())} ps"
        back = np.diff(t) < 0
        inner = off[1:-1]                   # a window's first click may precede the last one's
        inner = inner[(inner > 0) & (inner < t.size)]
        back[inner - 1] = False
        if back.any():
            j = int(np.flatnonzero(back)[0]) + 1
            i = int(np.searchsorted(off, j, side="right")) - 1
            where = f"in window entry {i} at click {j}" if batch else f"at index {j}"
            return f"time_tags_ps not sorted {where} ({int(t[j - 1])} > {int(t[j])})"
        if int(s.max()) >= n_settings:
            return f"setting_index {int(s.max())} out of range for {n_settings} settings"
        if not (np.abs(o.astype(np.int16)) == 1).all():
            return "outcome must be +1 or -1"
    return ""


def clicks_batch_windows(m: DetectorClicksBatch) -> list:
    """The windows of a checked DetectorClicksBatch: ``[(ClickWindow, (times_ps, setting,
    outcome))]``, the arrays views into the message's."""
    off = _np(m.click_offsets, np.uint32).tolist()
    t = _np(m.time_tags_ps, np.int64)
    s = _np(m.setting_index, np.uint8)
    o = _np(m.outcome, np.int8)
    out = []
    for i, (t0, t1, k, seq, lt, lr) in enumerate(zip(
            _np(m.window_start_ns, np.int64).tolist(), _np(m.window_end_ns, np.int64).tolist(),
            _np(m.window_index, np.uint64).tolist(), _np(m.sequence, np.uint64).tolist(),
            _np(m.light_time_s, np.float64).tolist(),
            _np(m.light_time_rate, np.float64).tolist())):
        a, b = off[i], off[i + 1]
        arrays = (t[a:b], s[a:b], o[a:b])
        out.append((ClickWindow(m.link_id, m.end, t0, t1, k, seq, lt, lr, *arrays), arrays))
    return out


def counts_batch_msg(link_id, scenario, source, settings, rows,
                     coincidence_window_s) -> CoincidenceCountsBatch:
    """CoincidenceCountsBatch of consecutive windows; ``rows``: per window ``(start_ns, end_ns,
    window_index, sequence, table, singles_a, singles_b, accidentals_expected)``, or those
    eight as columns (arrays of the windows, the tables stacked)."""
    m = CoincidenceCountsBatch()
    cols = list(zip(*rows)) if isinstance(rows, list) else rows
    m.header.stamp = time_msg(int(cols[1][-1]))
    m.link_id, m.scenario, m.source = link_id, scenario, source
    for name, code, dtype, col in (("window_start_ns", "q", np.int64, 0),
                                   ("window_end_ns", "q", np.int64, 1),
                                   ("window_index", "Q", np.uint64, 2),
                                   ("sequence", "Q", np.uint64, 3),
                                   ("singles_a", "Q", np.uint64, 5),
                                   ("singles_b", "Q", np.uint64, 6),
                                   ("accidentals_expected", "d", np.float64, 7)):
        setattr(m, name, _arr(code, np.asarray(cols[col], dtype=dtype)))
    _set_settings(m, settings)
    m.counts = _arr("I", np.asarray(cols[4], dtype=np.uint32).ravel())
    m.coincidence_window_s = float(coincidence_window_s)
    return m


def check_counts_batch(m: CoincidenceCountsBatch, link_id: str, t_acq_ns: int, epoch_ns: int,
                       max_entries: int, max_windows: int) -> str:
    """Why a CoincidenceCountsBatch cannot be used ("" when it can): every check of
    :func:`check_counts` on each window, and the batch's own (lengths, consecutive windows, at
    most ``max_windows`` of them)."""
    if m.link_id != link_id:
        return f"link_id {m.link_id!r} does not match the topic's link {link_id!r}"
    why = _check_batch_windows(m, t_acq_ns, epoch_ns, max_windows,
                               ("singles_a", "singles_b", "accidentals_expected"))
    if why:
        return why
    n = len(m.window_index)
    na, nb = m.n_settings_a, m.n_settings_b
    if na < 1 or nb < 1:
        return "n_settings_a and n_settings_b must be >= 1"
    per = na * nb * 4
    if per > max_entries:
        return f"{per} counts in one window, more than max_clicks_per_window={max_entries}"
    if len(m.counts) != n * per:
        return (f"counts has {len(m.counts)} entries, windows * n_settings_a * n_settings_b "
                f"* 4 = {n * per}")
    why = _check_settings_fields(m)
    if why:
        return why
    if not np.isfinite(_np(m.accidentals_expected, np.float64)).all() \
            or not math.isfinite(m.coincidence_window_s):
        return "accidentals_expected / coincidence_window_s must be finite"
    return ""


def counts_batch_windows(m: CoincidenceCountsBatch) -> list:
    """The windows of a checked CoincidenceCountsBatch: ``[(CountsWindow, table int64 (nA, nB,
    2, 2))]``."""
    tables = _np(m.counts, np.uint32).astype(np.int64).reshape(
        -1, m.n_settings_a, m.n_settings_b, 2, 2)
    return [(CountsWindow(m.link_id, m.scenario, m.source, t0, t1, k, seq, sa, sb, acc),
             tables[i])
            for i, (t0, t1, k, seq, sa, sb, acc) in enumerate(zip(
                _np(m.window_start_ns, np.int64).tolist(), _np(m.window_end_ns, np.int64).tolist(),
                _np(m.window_index, np.uint64).tolist(), _np(m.sequence, np.uint64).tolist(),
                _np(m.singles_a, np.uint64).tolist(), _np(m.singles_b, np.uint64).tolist(),
                _np(m.accidentals_expected, np.float64).tolist()))]
