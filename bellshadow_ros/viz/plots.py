"""Time-series plots per link: S with its +-n sigma band and the S = 2 line, QBER with the
11 % line, coincidence rate."""

from __future__ import annotations

import math

import rerun as rr

from . import style

#: QBER above which no secure key can be distilled (BB84-type bound), fraction.
QBER_LIMIT = 0.11


def log_plot_styles(rec: rr.RecordingStream, link_id: str, n_sigma: float) -> None:
    """Static names, colours and widths of one link's series (once per link)."""
    c = style.series_color(link_id)
    faint = c[:3] + (120,)
    rec.log(f"/plots/s/{link_id}/mean", rr.SeriesLines(colors=c, names=f"{link_id} S",
                                                       widths=2.0), static=True)
    for side, sign in (("lower", "-"), ("upper", "+")):
        rec.log(f"/plots/s/{link_id}/{side}", rr.SeriesLines(
            colors=faint, names=f"{link_id} S {sign}{n_sigma:g}σ", widths=1.0), static=True)
    rec.log(f"/plots/qber/{link_id}", rr.SeriesLines(colors=c, names=f"{link_id} QBER",
                                                     widths=2.0), static=True)
    rec.log(f"/plots/rate/{link_id}", rr.SeriesLines(colors=c, names=f"{link_id} rate (Hz)",
                                                     widths=2.0), static=True)


def log_reference_styles(rec: rr.RecordingStream) -> None:
    """Static styles of the reference lines (S = 2, S = 2 sqrt 2, QBER = 11 %)."""
    rec.log("/plots/s/local_bound", rr.SeriesLines(colors=(255, 255, 255, 200),
                                                   names="S = 2 (local bound)", widths=1.0),
            static=True)
    rec.log("/plots/s/tsirelson", rr.SeriesLines(colors=(160, 160, 160, 150),
                                                 names="S = 2√2", widths=1.0), static=True)
    rec.log("/plots/qber/security_limit", rr.SeriesLines(
        colors=(255, 255, 255, 200), names="QBER = 11 %", widths=1.0), static=True)


def log_reference_lines(rec: rr.RecordingStream) -> None:
    """The reference lines at the current time (log with every Bell-test update)."""
    rec.log("/plots/s/local_bound", rr.Scalars(2.0))
    rec.log("/plots/s/tsirelson", rr.Scalars(style.S_TSIRELSON))
    rec.log("/plots/qber/security_limit", rr.Scalars(QBER_LIMIT))


def log_bell_test(rec: rr.RecordingStream, link_id: str, s_mean: float, s_sigma: float,
                  n_sigma: float, qber: float, coincidence_rate_hz: float) -> None:
    """One link's Bell test at the current time. NaN values are logged as they are (Rerun
    leaves a gap), so nothing is dropped silently."""
    rec.log(f"/plots/s/{link_id}/mean", rr.Scalars(s_mean))
    half = n_sigma * s_sigma if math.isfinite(s_sigma) else math.nan
    rec.log(f"/plots/s/{link_id}/lower", rr.Scalars(s_mean - half))
    rec.log(f"/plots/s/{link_id}/upper", rr.Scalars(s_mean + half))
    rec.log(f"/plots/qber/{link_id}", rr.Scalars(qber))
    rec.log(f"/plots/rate/{link_id}", rr.Scalars(coincidence_rate_hz))
