"""The viewer's legend: what the colours and points mean, as a static Markdown document (a
one-paragraph key first: the legend's panel shows its first lines)."""

from __future__ import annotations

import rerun as rr

from . import style

#: Entity of the legend (the blueprint's "Legend" panel, under the globe).
LEGEND_ENTITY = "/legend"


def _hex(rgba) -> str:
    return "#{:02x}{:02x}{:02x}".format(*(int(c) for c in list(rgba)[:3]))


def legend_markdown() -> str:
    """The legend's text; colours from :mod:`.style`, so it says what is drawn."""
    lo, hi = style.CELL_RAMP_LO, style.CELL_RAMP_HI
    stops = style.PROBABILITY_STOPS
    return f"""**Key** — satellite: yellow · station: blue · link: green passed, red failed, grey no
test yet · Bell shadow: amber (S ≈ 2) to green (S = 2√2) · visible, failing: light slate ·
visibility shadow: white (globe) / dark (map) outline · time: sim_time (bottom bar)

# bellshadow: what you see

**Globe and map**
- satellites: yellow ({_hex(style.SATELLITE)}) points with their past ground track
- stations: blue ({_hex(style.STATION)}) points; cities: white points (labels on the near side)
- coastlines ({_hex(style.COASTLINE)}) and borders ({_hex(style.BORDER)}): Natural Earth 1:110m
- links, satellite to station, by the link's latest Bell test: green ({_hex(style.PASS)})
  passed, red ({_hex(style.FAIL)}) failed, grey ({_hex(style.NO_TEST)}) no test yet

**Shadows** (one point per grid cell the satellite sees; the white line is the outline of the
*visibility shadow*)
- in the *Bell shadow* (the cell's test passed): from amber ({_hex(lo)}, S just above 2) to
  green ({_hex(hi)}, S = 2√2)
- visible but failing: light slate ({_hex(style.CELL_OUTSIDE)}); S undefined (a run with an
  empty setting pair, or not sampled because it provably cannot pass): dark slate
  ({_hex(style.CELL_UNDEFINED)})
- with `shadow.engine: tabulated`, the *Pass probability* tabs colour every cell by its
  probability of passing, from violet ({_hex(stops[0])}, 0, faint) to yellow
  ({_hex(stops[-1])}, 1, opaque); the verdicts drawn are one draw of it

**Plots** (sim time on the x axis)
- CHSH S: per link S_mean with its ±n σ band; the test passes when S_mean − nσ ≥ 2 and every
  run is defined (the S = 2 line; 2√2 is the quantum bound)
- QBER: pooled over the key-basis coincidences (the 11 % line: no key above it)
- shadow area: per satellite the visibility and Bell shadows, km²; with the tabulated engine
  also the expected Bell shadow (Σ cell area × P) and its ±1 standard-deviation band
"""


def log_legend(rec: rr.RecordingStream) -> None:
    """Log the legend once, static."""
    rec.log(LEGEND_ENTITY, rr.TextDocument(legend_markdown(), media_type=rr.MediaType.MARKDOWN),
            static=True)
