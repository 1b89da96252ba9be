"""Bell (CHSH) statistics from coincidence tables (docs/physics.md §4).

A coincidence table has shape ``(..., nA, nB, 2, 2)`` and counts
coincidences indexed ``[i, j, oa, ob]``: setting ``i`` at A, ``j`` at B,
outcome index 0 for +1 and 1 for -1.  A test's tables carry a runs axis just
before the table axes: ``(..., n_runs, nA, nB, 2, 2)``.

Sign convention.  With ``(a1, a2) = (0, 45) deg``, ``(b1, b2) = (-22.5,
+22.5) deg`` and the singlet correlator ``E(a, b) = -cos 2(a - b)``, the raw
combination ``E11 + E12 - E21 + E22`` is ``-2 sqrt 2``.  We report
``S = chsh_sign * (E11 + E12 - E21 + E22)`` with ``chsh_sign = -1`` by
default, so the ideal singlet gives ``S = +2 sqrt 2 = |S|``.  The sign is a
fixed property of the :class:`Settings`, never taken per run: a run's S is a
signed number (noise does not bias ``S_mean`` upwards as ``|S|`` would), and
the verdict is ``S_mean - n sigma_S >= 2``.  With ``b1 = +22.5`` first the
same formula gives S = 0 for the singlet (the contract's warning).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import lru_cache

import numpy as np


@dataclass(frozen=True)
class Settings:
    """Analyser settings of both parties.

    ``angles_a_deg`` / ``angles_b_deg``: every analyser angle a party can
    pick (degrees), ``probs_a`` / ``probs_b`` the probability of picking each
    per detection (``None``: uniform).  ``chsh_a`` / ``chsh_b``: the indices
    (into the angle lists) of ``(a1, a2)`` and ``(b1, b2)``, in that order.
    ``key_a`` / ``key_b``: indices of key (QKD) settings; key-basis pairs are
    those ``(i, j)`` with ``i in key_a``, ``j in key_b`` and equal angles
    (mod 180 deg).  ``chsh_sign`` multiplies ``E11 + E12 - E21 + E22``
    (see the module docstring).
    """

    angles_a_deg: tuple = (0.0, 45.0)
    angles_b_deg: tuple = (-22.5, 22.5)
    probs_a: tuple | None = None
    probs_b: tuple | None = None
    chsh_a: tuple = (0, 1)
    chsh_b: tuple = (0, 1)
    key_a: tuple = ()
    key_b: tuple = ()
    chsh_sign: int = -1

    def __post_init__(self):
        a = tuple(float(x) for x in self.angles_a_deg)
        b = tuple(float(x) for x in self.angles_b_deg)
        object.__setattr__(self, "angles_a_deg", a)
        object.__setattr__(self, "angles_b_deg", b)
        for name, angles in (("angles_a_deg", a), ("angles_b_deg", b)):
            if len(angles) < 1 or not np.all(np.isfinite(angles)):
                raise ValueError(f"{name} must be a non-empty list of finite angles")
            if len(angles) > 255:
                raise ValueError(f"{name}: at most 255 settings")
        for name, probs, n in (("probs_a", self.probs_a, len(a)),
                               ("probs_b", self.probs_b, len(b))):
            if probs is None:
                p = np.full(n, 1.0 / n)
            else:
                p = np.asarray(probs, dtype=float)
                if p.shape != (n,):
                    raise ValueError(f"{name} must have one probability per angle ({n})")
                if np.isnan(p).any() or (p < 0).any() or abs(p.sum() - 1.0) > 1e-9:
                    raise ValueError(f"{name} must be non-negative and sum to 1")
            object.__setattr__(self, name, tuple(float(x) for x in p))
        for name, idx, n, size in (("chsh_a", self.chsh_a, len(a), 2),
                                   ("chsh_b", self.chsh_b, len(b), 2),
                                   ("key_a", self.key_a, len(a), None),
                                   ("key_b", self.key_b, len(b), None)):
            idx = tuple(int(i) for i in idx)
            if size is not None and len(idx) != size:
                raise ValueError(f"{name} must hold exactly {size} indices")
            if any(i < 0 or i >= n for i in idx):
                raise ValueError(f"{name} indices must be in [0, {n})")
            object.__setattr__(self, name, idx)
        if self.chsh_sign not in (-1, 1):
            raise ValueError("chsh_sign must be -1 or +1")

    @classmethod
    def chsh(cls, angles_a_deg=(0.0, 45.0), angles_b_deg=(-22.5, 22.5)):
        """CHSH-only settings (the paper's by default), uniform probabilities."""
        return cls(angles_a_deg=angles_a_deg, angles_b_deg=angles_b_deg)

    @classmethod
    def qkd(cls):
        """CHSH plus key settings {0, 45} deg at both ends.

        A picks from (0, 45) (both CHSH and key), B from
        (-22.5, 22.5, 0, 45) (CHSH, then key), uniformly.
        """
        return cls(angles_a_deg=(0.0, 45.0), angles_b_deg=(-22.5, 22.5, 0.0, 45.0),
                   chsh_a=(0, 1), chsh_b=(0, 1), key_a=(0, 1), key_b=(2, 3))

    @property
    def n_a(self):
        return len(self.angles_a_deg)

    @property
    def n_b(self):
        return len(self.angles_b_deg)

    @property
    def key_pairs(self):
        """List of ``(i, j)`` key-basis setting pairs (same angle mod 180 deg)."""
        out = []
        for i in self.key_a:
            for j in self.key_b:
                d = (self.angles_a_deg[i] - self.angles_b_deg[j]) % 180.0
                if min(d, 180.0 - d) < 1e-9:
                    out.append((i, j))
        return out


def correlation(settings, visibility=1.0, rotation_rad=0.0):
    """Singlet correlator ``E_ij = -V cos 2(a_i - b_j - rotation)``, shape (..., nA, nB).

    ``visibility`` (source visibility / white-noise mixture, any shape) and
    ``rotation_rad`` (rotation of B's polarisation frame relative to A's:
    B's analyser at ``b`` acts as ``b + rotation``) broadcast over leading axes.
    """
    a = np.radians(np.asarray(settings.angles_a_deg))[:, None]
    b = np.radians(np.asarray(settings.angles_b_deg))[None, :]
    v = np.asarray(visibility, dtype=float)[..., None, None]
    rot = np.asarray(rotation_rad, dtype=float)[..., None, None]
    return -v * np.cos(2.0 * (a - b - rot))


def true_pair_outcome_probabilities(settings, visibility=1.0, rotation_rad=0.0):
    """Born-rule outcome probabilities of a true pair, shape (..., nA, nB, 2, 2).

    ``P(oa, ob | i, j) = (1 + oa ob E_ij) / 4``: marginals are uniform, so
    ``P(++) = P(--)`` and ``P(+-) = P(-+)``.  Shared by the click level
    (drawing outcomes) and the count level (splitting counts).
    """
    e = correlation(settings, visibility, rotation_rad)
    sign = np.array([[1.0, -1.0], [-1.0, 1.0]])
    return (1.0 + e[..., None, None] * sign) / 4.0


def ideal_chsh(settings, visibility=1.0, rotation_rad=0.0):
    """Expected S (this module's sign convention) for a pair of given visibility."""
    e = correlation(settings, visibility, rotation_rad)
    return _combine(e, settings)


def _combine(e, settings):
    (a1, a2), (b1, b2) = settings.chsh_a, settings.chsh_b
    raw = e[..., a1, b1] + e[..., a1, b2] - e[..., a2, b1] + e[..., a2, b2]
    return settings.chsh_sign * raw


def _check_tables(tables, settings, pairs=False):
    """``tables`` as an array after checking shape (..., nA, nB, 2, 2) -- pair tables
    (..., nA, nB, 2) with ``pairs`` -- and that they hold non-negative counts, no NaN."""
    t = np.asarray(tables)
    what, tail = ("pair tables", (settings.n_a, settings.n_b, 2)) if pairs else \
        ("tables", (settings.n_a, settings.n_b, 2, 2))
    if t.ndim < len(tail) or t.shape[-len(tail):] != tail:
        raise ValueError(f"{what} must have shape (..., {', '.join(map(str, tail))}), "
                         f"got {t.shape}")
    if not np.issubdtype(t.dtype, np.integer):
        if np.isnan(t).any():
            raise ValueError(f"{what} contain NaN")
    if t.size and t.min() < 0:
        raise ValueError(f"{what} must be non-negative counts")
    return t


def _check_pairs(pairs, settings):
    return _check_tables(pairs, settings, pairs=True)


def pair_counts(tables, settings):
    """Pair tables of full tables: (..., nA, nB, 2) with ``[..., 0] = N(++) + N(--)`` (equal
    outcomes) and ``[..., 1] = N(+-) + N(-+)``; every Bell statistic depends on these only."""
    t = _check_tables(tables, settings)
    return np.stack((t[..., 0, 0] + t[..., 1, 1], t[..., 0, 1] + t[..., 1, 0]), axis=-1)


def chsh_pairs(pairs, settings):
    """:func:`chsh` of pair tables (..., nA, nB, 2) (:func:`pair_counts`): ``(S, defined)``."""
    t = _check_pairs(pairs, settings)
    s, _ = _chsh_and_total(t.reshape(t.shape[:-3] + (-1,)), settings, True)
    return s, ~np.isnan(s)


def correlators(tables, settings):
    """Correlators ``E_ij = (N_same - N_diff) / (N_same + N_diff)`` and their ``defined`` mask.

    Returns ``(E, defined)``, both shape (..., nA, nB); ``E`` is NaN where a
    setting pair has no coincidence (``defined`` False).
    """
    t = _check_tables(tables, settings)
    same = t[..., 0, 0] + t[..., 1, 1]
    diff = t[..., 0, 1] + t[..., 1, 0]
    n = same + diff
    defined = n > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        e = np.where(defined, (same - diff) / np.where(defined, n, 1), np.nan)
    return e, defined


def chsh(tables, settings):
    """CHSH value per table: ``(S, defined)``, shape (...).

    A table with no coincidence in one of its four CHSH setting pairs has no
    S: ``defined`` is False and ``S`` is NaN there (a marker, not a value;
    never average it away -- see :func:`bell_test`).
    """
    t = _check_tables(tables, settings)
    s, _ = _chsh_and_total(t.reshape(t.shape[:-4] + (-1,)), settings, False)
    return s, ~np.isnan(s)


def _chsh_and_total(t, settings, pairs):
    """S (NaN where undefined) and the coincidence total of tables ``t`` (..., cells), (...).

    Integer tables: per CHSH setting pair ``same - diff`` and ``same + diff`` as exact int64
    row sums (:func:`_chsh_cells`), in column blocks that stay in cache; other tables: one
    matrix product with :func:`_chsh_matrix`.  Tables stored cell-major (as
    :func:`tables.sample_tables` returns them) are read in place.
    """
    rows, fold = _cell_rows(t)
    if not np.issubdtype(rows.dtype, np.integer):
        x = _chsh_matrix(settings, pairs).T @ rows.astype(float)
        with np.errstate(invalid="ignore", divide="ignore"):
            e = x[:4] / x[4:8]  # 0 / 0 = NaN where a setting pair is empty
        s = e[0] + e[1] - e[2] + e[3]  # in this order, whatever the BLAS
        s *= settings.chsh_sign
        return fold(s), fold(x[8])
    same_cells, diff_cells = _chsh_cells(settings, pairs)
    n = rows.shape[1]
    s, total = np.empty(n), np.empty(n, dtype=np.int64)
    e = np.empty((4, min(n, _CHSH_BLOCK_COLUMNS)))
    for c0 in range(0, n, _CHSH_BLOCK_COLUMNS):
        r = rows[:, c0:c0 + _CHSH_BLOCK_COLUMNS]
        w = r.shape[1]
        for k in range(4):
            same = _row_sum(r, same_cells[k])
            diff = _row_sum(r, diff_cells[k])
            num = np.subtract(same, diff)
            same += diff
            with np.errstate(invalid="ignore", divide="ignore"):
                np.divide(num, same, out=e[k, :w])  # 0 / 0 = NaN where a setting pair is empty
        out = s[c0:c0 + w]
        np.add(e[0, :w], e[1, :w], out=out)  # e0 + e1 - e2 + e3, in this order
        out -= e[2, :w]
        out += e[3, :w]
        out *= settings.chsh_sign
        np.sum(r, axis=0, dtype=np.int64, out=total[c0:c0 + w])
    return fold(s), fold(total.astype(float))


def _row_sum(r, cells):
    """Sum of rows ``cells`` of ``r`` as a fresh int64 array."""
    out = r[cells[0]].astype(np.int64)
    for c in cells[1:]:
        out += r[c]
    return out


_CHSH_BLOCK_COLUMNS = 1 << 14
"""Tables per block of :func:`_chsh_and_total` (a block's work arrays stay in cache)."""


@lru_cache(maxsize=64)
def _chsh_cells(settings, pairs=False):
    """Flat cell indices of the equal- and opposite-outcome counts of the CHSH setting pairs
    (a1 b1), (a1 b2), (a2 b1), (a2 b2): ``(same, diff)``, each 4 tuples (see
    :func:`_chsh_matrix`)."""
    (a1, a2), (b1, b2) = settings.chsh_a, settings.chsh_b
    same, diff = [], []
    for i, j in ((a1, b1), (a1, b2), (a2, b1), (a2, b2)):
        base = i * settings.n_b + j
        if pairs:
            same.append((2 * base,))
            diff.append((2 * base + 1,))
        else:
            same.append((4 * base, 4 * base + 3))
            diff.append((4 * base + 1, 4 * base + 2))
    return tuple(same), tuple(diff)


def _cell_rows(t):
    """``t`` (..., cells) as rows (cells, N), and a function folding an (N,) result back to
    a C-contiguous (...).  No copy when ``t`` is C-contiguous or stored cell-major."""
    lead = t.shape[:-1]
    if t.flags.c_contiguous or t.ndim == 1:
        return t.reshape(-1, t.shape[-1]).T, lambda v: v.reshape(lead)
    cm = np.moveaxis(t, -1, 0)
    order = sorted(range(len(lead)), key=lambda k: -cm.strides[k + 1])  # memory order
    cmp = cm.transpose([0] + [k + 1 for k in order])
    inv = np.argsort(order)
    return cmp.reshape(cmp.shape[0], -1), \
        lambda v: np.ascontiguousarray(v.reshape(cmp.shape[1:]).transpose(inv))


@lru_cache(maxsize=64)
def _chsh_matrix(settings, pairs=False):
    """(cells, 9) matrix over flat full tables (nA*nB*4 cells) or pair tables (nA*nB*2):
    columns 0-3 give N_same - N_diff, 4-7 N_same + N_diff for the setting pairs
    (a1 b1), (a1 b2), (a2 b1), (a2 b2); column 8 the table's total."""
    (a1, a2), (b1, b2) = settings.chsh_a, settings.chsh_b
    if pairs:
        m = np.zeros((settings.n_a, settings.n_b, 2, 9))
        sign = np.array([1.0, -1.0])
    else:
        m = np.zeros((settings.n_a, settings.n_b, 2, 2, 9))
        sign = np.array([[1.0, -1.0], [-1.0, 1.0]])
    for k, (i, j) in enumerate(((a1, b1), (a1, b2), (a2, b1), (a2, b2))):
        m[i, j, ..., k] = sign
        m[i, j, ..., 4 + k] = 1.0
    m[..., 8] = 1.0
    m = m.reshape(-1, 9)
    m.flags.writeable = False  # cached: shared by every call with these settings
    return m


def qber(tables, settings):
    """Quantum bit error rate over key-basis coincidences: ``(q, n_key, n_err)``.

    Key-basis coincidences are those in :attr:`Settings.key_pairs` (same
    basis at both ends).  For the singlet same-angle outcomes are
    anticorrelated, so an error is a coincidence with equal outcomes.
    ``q = n_err / n_key`` is NaN where ``n_key == 0`` (undefined) and for
    settings without key pairs.  Shapes (...).
    """
    t = _check_tables(tables, settings)
    pairs = settings.key_pairs
    if not pairs:
        shape = t.shape[:-4]
        z = np.zeros(shape, dtype=np.int64)
        return np.full(shape, np.nan), z, z
    n_key = sum(t[..., i, j, :, :].sum(axis=(-1, -2)) for i, j in pairs)
    n_err = sum(t[..., i, j, 0, 0] + t[..., i, j, 1, 1] for i, j in pairs)
    with np.errstate(invalid="ignore", divide="ignore"):
        q = np.where(n_key > 0, n_err / np.where(n_key > 0, n_key, 1), np.nan)
    return q, n_key, n_err


def _qber_pairs(pairs, settings):
    """:func:`qber` of pair tables: the errors are the equal-outcome counts of key pairs."""
    keys = settings.key_pairs
    shape = pairs.shape[:-3]
    if not keys:
        z = np.zeros(shape, dtype=np.int64)
        return np.full(shape, np.nan), z, z
    n_key = sum(pairs[..., i, j, 0] + pairs[..., i, j, 1] for i, j in keys)
    n_err = sum(pairs[..., i, j, 0] for i, j in keys)
    with np.errstate(invalid="ignore", divide="ignore"):
        q = np.where(n_key > 0, n_err / np.where(n_key > 0, n_key, 1), np.nan)
    return q, n_key, n_err


@dataclass
class BellTest:
    """Result of a Bell test over n_runs runs; every field has shape (...).

    ``s_mean`` and ``s_sigma`` (sample std, ddof=1) are taken over the
    *defined* runs and must be read together with ``n_undefined``;
    ``passed`` applies the strict rule: no undefined run and
    ``s_mean - n_sigma * s_sigma >= 2``.  ``qber`` pools key-basis
    coincidences over all runs (NaN where none: undefined);
    ``qber_run_mean`` averages per-run QBER over runs where it is defined.
    ``coincidence_rate_hz`` is the mean coincidences per run / ``t_acq_s``
    (NaN if ``t_acq_s`` was not given).
    """

    s: np.ndarray
    defined: np.ndarray
    s_mean: np.ndarray
    s_sigma: np.ndarray
    n_runs: int
    n_undefined: np.ndarray
    n_sigma: float
    passed: np.ndarray
    qber: np.ndarray
    qber_run_mean: np.ndarray
    n_key: np.ndarray
    coincidences_per_run: np.ndarray
    coincidence_rate_hz: np.ndarray


def _nan_mean_std(x, axis=-1):
    """Mean and sample std (ddof=1) of ``x`` over ``axis``, NaN entries left out; NaN where
    fewer than 1 (mean) or 2 (std) entries are left."""
    with warnings.catch_warnings():  # all-NaN slices give NaN, as wanted
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(x, axis=axis), np.nanstd(x, axis=axis, ddof=1)


def verdict(s_mean, s_sigma, n_undefined, n_sigma=1.0):
    """Strict verdict: ``n_undefined == 0 and s_mean - n_sigma * s_sigma >= 2``."""
    s_mean = np.asarray(s_mean, dtype=float)
    s_sigma = np.asarray(s_sigma, dtype=float)
    with np.errstate(invalid="ignore"):
        ok = (s_mean - n_sigma * s_sigma) >= 2.0
    return ok & np.isfinite(s_mean) & np.isfinite(s_sigma) & (np.asarray(n_undefined) == 0)


def test_at(result: BellTest, i: int) -> BellTest:
    """Test ``i`` of the tests of ``bell_test`` of tables ``(n_tests, n_runs, ...)``."""
    return BellTest(**{f: (v[i] if isinstance(v, np.ndarray) and v.ndim else v)
                       for f, v in vars(result).items()})


def bell_test(tables, settings, n_sigma=1.0, t_acq_s=None, pairs=False):
    """Bell test over the runs axis of ``tables`` (..., n_runs, nA, nB, 2, 2).

    Returns a :class:`BellTest`.  ``n_sigma`` must be >= 0.  ``pairs=True``: ``tables``
    are pair tables (..., n_runs, nA, nB, 2) (:func:`pair_counts`); same result.
    """
    if not (np.isfinite(n_sigma) and n_sigma >= 0):
        raise ValueError("n_sigma must be a finite number >= 0")
    t = _check_tables(tables, settings, pairs)
    k = 3 if pairs else 4  # table axes
    if t.ndim < k + 1:
        what, tail = ("pair tables", "2") if pairs else ("tables", "2, 2")
        raise ValueError(f"{what} need a runs axis: shape (..., n_runs, nA, nB, {tail})")
    s, total = _chsh_and_total(t.reshape(t.shape[:-k] + (-1,)), settings, pairs)
    q_run, n_key_run, n_err_run = (_qber_pairs if pairs else qber)(t, settings)
    n_runs = t.shape[-k - 1]
    defined = ~np.isnan(s)
    per_run = total.mean(axis=-1)
    s_mean, s_sigma = _nan_mean_std(s)
    n_undef = (~defined).sum(axis=-1)
    n_key = n_key_run.sum(axis=-1)
    n_err = n_err_run.sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        q_pool = np.where(n_key > 0, n_err / np.where(n_key > 0, n_key, 1), np.nan)
    if settings.key_pairs:
        q_mean, _ = _nan_mean_std(q_run)
    else:  # no key basis: every run's QBER is undefined
        q_mean = np.full(np.shape(q_run)[:-1], np.nan)
    if t_acq_s is None:
        rate = np.full(np.shape(per_run), np.nan)
    else:
        rate = per_run / np.asarray(t_acq_s, dtype=float)
    return BellTest(s=s, defined=defined, s_mean=s_mean, s_sigma=s_sigma,
                    n_runs=n_runs, n_undefined=n_undef, n_sigma=float(n_sigma),
                    passed=verdict(s_mean, s_sigma, n_undef, n_sigma),
                    qber=q_pool, qber_run_mean=q_mean, n_key=n_key,
                    coincidences_per_run=per_run, coincidence_rate_hz=rate)
