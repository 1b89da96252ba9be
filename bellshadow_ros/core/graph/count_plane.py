"""Count-mode windows of many links at once: the single-downlink links visible over one
geometry bracket as rows of its two samples' columns (:class:`CountRows`), so that a window's
interpolation, link budgets, rates and cell means are a few numpy calls for all of them
(:func:`draw_rows`), element by element the arithmetic of :func:`.link_state.window_budget`
and :func:`.window.count_window`, and each window's draws from its own generator
(:func:`.schedule.window_rng`'s, seeded for all rows at once: :mod:`.seeds`): the same
tables as link by link, bit for bit.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..physics.rates import cell_means, coincidence_rates
from ..physics.scenarios import SINGLE_DOWNLINK
from .link_state import SampleColumns, noise_hz, station_noise_hz
from .plan import MODE_COUNT
from .schedule import STREAM_EMIT, stable_hash
from .seeds import WindowGenerators, pcg64_seeds
from .window import PhysicsParams

#: The column of eta_total in SampleColumns' values.
ETA_COLUMN = 4


class CountRows:
    """The visible single-downlink count links of one bracket ``(s0, s1)``: ``link_ids``,
    their ``specs`` and ``settings``, their rows ``i0`` / ``i1`` in the two samples, and per
    row the index of its station in ``station_ids``; ``groups``: row indices per settings
    (equal settings: one group)."""

    def __init__(self, link_ids, specs, settings, i0, i1, station_ids, station_index):
        self.link_ids, self.specs, self.settings = link_ids, specs, settings
        self.i0 = np.asarray(i0, dtype=np.intp)
        self.i1 = np.asarray(i1, dtype=np.intp)
        self.station_ids = station_ids
        self.station_index = np.asarray(station_index, dtype=np.intp)
        # window_rng's link words
        self.hashes = np.array([stable_hash(lid) for lid in link_ids], dtype=np.uint64)
        by = {}
        for j, s in enumerate(settings):
            by.setdefault(s, []).append(j)          # equal settings: one group
        self.groups = [np.asarray(js, dtype=np.intp) for js in by.values()]

    def __len__(self) -> int:
        return len(self.link_ids)


def split_rows(plan: dict, visible_ids: list, s0, s1) -> tuple:
    """``(CountRows or None, [the other visible link ids])``: the links of ``visible_ids``
    (visible at both samples) that are count-mode single downlinks on samples kept as columns
    go to rows; the rest are emulated link by link."""
    if not (isinstance(s0, SampleColumns) and isinstance(s1, SampleColumns)):
        return None, list(visible_ids)
    rest, lids, specs, sets, i0, i1, st_index, st_ids = [], [], [], [], [], [], [], {}
    for lid in visible_ids:
        spec, settings = plan[lid]
        g = spec.ground_links[0] if spec.scenario == SINGLE_DOWNLINK else None
        if spec.mode != MODE_COUNT or g is None or g in s0._set or g in s1._set:
            rest.append(lid)
            continue
        lids.append(lid)
        specs.append(spec)
        sets.append(settings)
        i0.append(s0.index[g])
        i1.append(s1.index[g])
        st_index.append(st_ids.setdefault(spec.stations[0], len(st_ids)))
    rows = CountRows(lids, specs, sets, i0, i1, list(st_ids), st_index) if lids else None
    return rows, rest


class RowWindows(NamedTuple):
    """One window of every row of a :class:`CountRows`, as columns (a row's values are the
    :class:`.window.CountWindow` of its link)."""
    tables: np.ndarray                # int64 (rows, nA, nB, 2, 2)
    singles_a: np.ndarray             # int64 (rows,)
    singles_b: np.ndarray             # int64 (rows,)
    accidentals_expected: np.ndarray  # float64 (rows,)


def draw_rows(rows: CountRows, seed: int, k: int, t_ns: int, s0, s1, stations: dict, hw,
              p: PhysicsParams, backgrounds: dict | None = None) -> RowWindows:
    """Window ``k`` (starting at ``t_ns``) of every link of ``rows``: per row, the
    :class:`.window.CountWindow` that :func:`.window.count_window` draws from the link's
    budget at ``t_ns`` (linear between the samples, as :func:`.link_state.interpolate_sample`):
    the same arithmetic on arrays, and each window's table and singles drawn in one call of
    its own generator (a generator's Poisson draws of an array are its draws one by one)."""
    span = s1.stamp_ns - s0.stamp_ns
    f = 0.0 if span <= 0 else (int(t_ns) - s0.stamp_ns) / span
    e0 = s0._values[rows.i0, ETA_COLUMN]
    e1 = s1._values[rows.i1, ETA_COLUMN]
    eta = e0 + (e1 - e0) * f
    eta = np.where(eta > 0.0, eta, 0.0)         # max(0.0, x): NaN and -0.0 give 0.0
    noise_b = np.array([station_noise_hz(stations[sid], True, backgrounds)
                        for sid in rows.station_ids], dtype=float)[rows.station_index]
    sat_dark = noise_hz(0.0, float(hw.sat_dark_count_rate_hz), False)
    t_acq, tau = p.t_acq_s, p.coincidence_window_s
    n_rows = len(rows)
    tables, singles = None, np.empty((n_rows, 2), dtype=np.int64)
    gens = WindowGenerators()       # set to each window's state in turn
    for js in rows.groups:
        n = len(js)
        r = coincidence_rates(np.full(n, hw.sat_detector_efficiency), eta[js],
                              np.full(n, sat_dark), noise_b[js], p.source_rate_hz, tau,
                              p.accidental_model)
        means = cell_means(np.broadcast_to(r.true_hz, n) * t_acq,
                           np.broadcast_to(r.accidental_hz, n) * t_acq,
                           rows.settings[js[0]], 1.0)
        if tables is None:
            tables = np.empty((n_rows,) + means.shape[1:], dtype=np.int64)
        # per row: the table's cells in C order, then the singles at a and at b
        lam = np.concatenate([means.reshape(n, -1),
                              (np.broadcast_to(r.singles_a_hz, n) * t_acq)[:, None],
                              (np.broadcast_to(r.singles_b_hz, n) * t_acq)[:, None]], axis=1)
        cells = lam.shape[1] - 2
        states = pcg64_seeds(seed, rows.hashes[js], int(k), STREAM_EMIT)
        for m, j in enumerate(js.tolist()):
            z = gens.at(states[m]).poisson(lam[m])
            tables[j] = z[:cells].reshape(means.shape[1:])
            singles[j] = z[cells:]
    sa, sb = singles[:, 0], singles[:, 1]
    acc = (sa.astype(float) * sb.astype(float)) * tau / t_acq if t_acq > 0 else \
        np.zeros(n_rows)                    # .window.expected_accidentals, as arrays
    return RowWindows(tables, sa, sb, acc)


class BracketRows:
    """:func:`split_rows` of the bracket a :class:`.link_state.GeometryHistory` last gave
    visible links for (its ``visible_key``), made once per bracket and plan."""

    def __init__(self):
        self.key, self.rows, self.rest = None, None, []

    def split(self, history, plan: dict, visible_ids: list, bracket) -> tuple:
        """``(CountRows or None, [other visible link ids])`` of ``bracket``."""
        if self.key != history.visible_key:
            self.rows, self.rest = split_rows(plan, visible_ids, *bracket)
            self.key = history.visible_key
        return self.rows, self.rest

    def draw(self, drawn: dict, seed, k, t_ns, bracket, stations, hw, p, backgrounds) -> int:
        """Window ``k`` of the rows of the last :meth:`split` (:func:`draw_rows`), kept in
        ``drawn`` (id(rows) -> (rows, [k], [RowWindows])); how many links it had."""
        if self.rows is None:
            return 0
        held = drawn.setdefault(id(self.rows), (self.rows, [], []))
        held[1].append(k)
        held[2].append(draw_rows(self.rows, seed, k, t_ns, *bracket, stations, hw, p,
                                 backgrounds))
        return len(self.rows)
