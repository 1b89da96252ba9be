"""Satellite orbits: TLE files and synthetic constellations, propagated with SGP4.

Both sources end up as ``sgp4`` element sets (:class:`sgp4.api.Satrec`), so one
code path propagates them all: :class:`Constellation` runs SGP4 over every
satellite at once and rotates the TEME output into the Earth-fixed ITRS frame
with Skyfield's own rotation matrices.

>>> ring = polar_ring(10, altitude_m=500e3, epoch_utc="2026-06-21T00:00:00Z")
>>> c = Constellation(ring)
>>> state = c.at(c.timescale.utc(2026, 6, 21, 0, 10))
>>> state.position_ecef_m.shape
(10, 3)
"""

from __future__ import annotations

import math
import os
import re
import stat
from dataclasses import dataclass
from datetime import datetime, timezone

import numpy as np
from sgp4.api import WGS72, Satrec, SatrecArray
from skyfield.api import EarthSatellite
from skyfield.constants import ANGVEL
from skyfield.framelib import itrs
from skyfield.sgp4lib import TEME

from .geometry import ecef_to_geodetic
from .time import TimeError, parse_utc, timescale

#: Earth's gravitational parameter used by SGP4 (WGS72), m^3/s^2.
MU_WGS72_M3PS2 = 398600.8e9
#: Earth's equatorial radius used by SGP4 (WGS72), metres.
RADIUS_WGS72_M = 6378135.0

SOURCE_TLE = 0
SOURCE_SYNTHETIC = 1

_SGP4_EPOCH = datetime(1949, 12, 31, tzinfo=timezone.utc)

#: Largest TLE file read, bytes (about 80 000 satellites in the three-line format).
MAX_TLE_FILE_BYTES = 16 * 1024 * 1024
#: Longest name line of a three-line element set, characters (Celestrak's are 24).
MAX_TLE_NAME = 69
#: A synthetic pattern's ``id_prefix``: its satellite ids ``<prefix>_NN`` become part of topic
#: names, like station ids (``stations.STATION_ID_PATTERN``).
ID_PREFIX_PATTERN = r"^[A-Za-z][A-Za-z0-9_]{0,47}$"
_ID_PREFIX = re.compile(ID_PREFIX_PATTERN)
_KINDS = {stat.S_IFDIR: "a directory", stat.S_IFCHR: "a character device",
          stat.S_IFBLK: "a block device", stat.S_IFIFO: "a pipe", stat.S_IFSOCK: "a socket"}


class OrbitError(ValueError):
    """A TLE or a synthetic constellation definition that cannot be used."""


def _shown(text: str, limit: int = 80) -> str:
    """The repr of an input string for a message, cut to ``limit`` characters."""
    r = repr(text)
    return r if len(r) <= limit else r[:limit - 3] + "..."


def show_path(path: str) -> str:
    """A file path as a message shows it: as is, or its repr if not printable; a path of more
    than 200 characters as its first 60 and last 100 (``/a/b...y/z.tle``)."""
    text = path if path.isprintable() else repr(path)
    return text if len(text) <= 200 else f"{text[:60]}...{text[-100:]}"


def read_text_file(path: str, max_bytes: int, error=OrbitError, what: str = "") -> str:
    """The text of a regular file of at most ``max_bytes`` bytes, decoded as strict UTF-8.

    Anything else (a missing file, a directory, a device such as /dev/zero, a pipe, a larger
    file, bytes that are not UTF-8) raises ``error`` with a message that starts with the path:
    ``x.tle: not UTF-8 text (byte 0xff at offset 3)``. Never blocks on a pipe or reads more
    than ``max_bytes + 1`` bytes.
    """
    shown = show_path(path)
    cannot = f"{shown}: cannot read {what}:" if what else f"{shown}: cannot read:"
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as e:
        raise error(f"{cannot} {e.strerror}") from None
    except ValueError as e:  # an embedded NUL
        raise error(f"{cannot} {e}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = _KINDS.get(stat.S_IFMT(st.st_mode), "a special file")
            raise error(f"{cannot} {kind}, not a regular file")
        if st.st_size > max_bytes:
            raise error(f"{shown}: larger than {max_bytes} bytes")
        with os.fdopen(fd, "rb") as f:
            fd = -1
            data = f.read(max_bytes + 1)
    except OSError as e:
        raise error(f"{cannot} {e.strerror}") from None
    finally:
        if fd >= 0:
            os.close(fd)
    if len(data) > max_bytes:
        raise error(f"{shown}: larger than {max_bytes} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise error(f"{shown}: not UTF-8 text (byte 0x{data[e.start]:02x} at offset "
                    f"{e.start})") from None


def check_id_prefix(prefix: str) -> str:
    """A synthetic pattern's ``id_prefix``, checked (OrbitError naming ``id_prefix``)."""
    if not isinstance(prefix, str) or not _ID_PREFIX.match(prefix):
        shown = _shown(prefix, 60) if isinstance(prefix, str) else type(prefix).__name__
        raise OrbitError(f"id_prefix: {shown} must start with a letter and use only letters, "
                         "digits and _ (at most 48 characters): satellite ids become part of "
                         "topic names")
    return prefix


@dataclass(frozen=True)
class Satellite:
    """One satellite: an id, its SGP4 element set, and where that came from."""

    id: str
    satrec: Satrec
    source: int
    source_detail: str

    @property
    def norad_id(self) -> int:
        return int(self.satrec.satnum)

    def to_skyfield(self, ts=None) -> EarthSatellite:
        """The same orbit as a Skyfield :class:`EarthSatellite` (for checks and plots)."""
        return EarthSatellite.from_satrec(self.satrec, ts or timescale())


def ros_token(name: str) -> str:
    """A name usable inside ROS topic names: lower case, runs of other characters as ``_``."""
    token = re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")
    return token if token and not token[0].isdigit() else f"sat_{token}"


def _tle_checksum(line: str) -> int:
    return sum(int(c) if c.isdigit() else (1 if c == "-" else 0) for c in line[:68]) % 10


def _check_tle_line(line: str, number: str, where: str) -> None:
    if len(line) < 69 or not line.startswith(number + " "):
        raise OrbitError(f"{where}: expected TLE line {number} of 69 characters, got "
                         f"{_shown(line)} ({len(line)} characters)")
    bad = next((i for i, c in enumerate(line) if not (c.isascii() and c.isprintable())), None)
    if bad is not None:
        raise OrbitError(f"{where}: TLE line {number} has {line[bad]!r} at column {bad + 1}: "
                         "only printable ASCII is allowed")
    if not line[68].isdigit() or int(line[68]) != _tle_checksum(line):
        raise OrbitError(f"{where}: TLE line {number} checksum is {line[68]!r}, "
                         f"expected {_tle_checksum(line)}")


def _name_of(line: str, where: str) -> str:
    name = line.strip()
    if name.startswith("0 "):
        name = name[2:].strip()
    if len(name) > MAX_TLE_NAME or not name.isprintable():
        raise OrbitError(f"{where}: expected a name line of at most {MAX_TLE_NAME} printable "
                         f"characters or TLE line 1, got {_shown(name, 60)}")
    return name


def load_tle_file(path: str) -> list[Satellite]:
    """Read a two- or three-line element file; several satellites per file.

    A satellite's id is its name line (three-line format) or its NORAD number. The file must
    be a regular file of at most :data:`MAX_TLE_FILE_BYTES` bytes of UTF-8 text (element lines:
    printable ASCII). Raises :class:`OrbitError` naming the file and line for malformed lines.
    """
    text = read_text_file(path, MAX_TLE_FILE_BYTES, OrbitError, "TLE file")
    where = show_path(path)
    raw = [ln.rstrip() for ln in text.removeprefix("\ufeff").split("\n")]
    lines = [(i + 1, ln) for i, ln in enumerate(raw) if ln.strip()]
    sats: list[Satellite] = []
    k = 0
    while k < len(lines):
        name = None
        lineno, ln = lines[k]
        if not ln.startswith("1 "):
            name = _name_of(ln, f"{where}:{lineno}")
            k += 1
            if k >= len(lines):
                raise OrbitError(f"{where}:{lineno}: name line {name!r} has no element lines")
        if k + 1 >= len(lines):
            raise OrbitError(f"{where}:{lines[k][0]}: TLE line 1 without line 2")
        (n1, l1), (n2, l2) = lines[k], lines[k + 1]
        _check_tle_line(l1, "1", f"{where}:{n1}")
        _check_tle_line(l2, "2", f"{where}:{n2}")
        if l1[2:7] != l2[2:7]:
            raise OrbitError(f"{where}:{n2}: line 2 catalogue number {l2[2:7]!r} "
                             f"differs from line 1's {l1[2:7]!r}")
        try:
            satrec = Satrec.twoline2rv(l1, l2)
        except (ValueError, TypeError) as e:
            raise OrbitError(f"{where}:{n1}: SGP4 cannot read the element set: {e}") from None
        if satrec.error:
            raise OrbitError(f"{where}:{n1}: SGP4 rejects the element set (error {satrec.error})")
        sat_id = ros_token(name) if name else f"norad_{satrec.satnum}"
        sats.append(Satellite(sat_id, satrec, SOURCE_TLE, os.path.basename(path)))
        k += 2
    if not sats:
        raise OrbitError(f"{where}: no element sets in file")
    return sats


# ------------------------------------------------------------------ synthetic orbits

def circular_mean_motion_radps(altitude_m: float) -> float:
    """Kepler mean motion of a circular orbit at this altitude, radians per second."""
    a_m = RADIUS_WGS72_M + altitude_m
    return math.sqrt(MU_WGS72_M3PS2 / a_m**3)


def circular_satrec(satnum: int, epoch: datetime, altitude_m: float, inclination_deg: float,
                    raan_deg: float, mean_anomaly_deg: float) -> Satrec:
    """An SGP4 element set for a circular orbit (eccentricity 0, no drag)."""
    if not 100e3 <= altitude_m <= 50000e3:
        raise OrbitError(f"altitude_m: {altitude_m} is outside 100 km .. 50000 km")
    if not 0.0 <= inclination_deg <= 180.0:
        raise OrbitError(f"inclination_deg: {inclination_deg} is outside 0..180")
    sat = Satrec()
    epoch_days = (epoch - _SGP4_EPOCH).total_seconds() / 86400.0
    no_kozai_radpmin = circular_mean_motion_radps(altitude_m) * 60.0
    sat.sgp4init(WGS72, "i", satnum, epoch_days, 0.0, 0.0, 0.0, 0.0, 0.0,
                 math.radians(inclination_deg), math.radians(mean_anomaly_deg % 360.0),
                 no_kozai_radpmin, math.radians(raan_deg % 360.0))
    if sat.error:
        raise OrbitError(f"SGP4 rejects the synthetic element set (error {sat.error})")
    return sat


def _epoch(epoch_utc: str) -> datetime:
    try:
        return parse_utc(epoch_utc, "epoch_utc")
    except TimeError as e:
        raise OrbitError(str(e)) from None


def polar_ring(n_satellites: int, altitude_m: float, epoch_utc: str,
               inclination_deg: float = 90.0, raan_deg: float = 0.0, phase_deg: float = 0.0,
               id_prefix: str = "ring", first_satnum: int = 90000) -> list[Satellite]:
    """N satellites equally spaced in one circular orbit plane (the paper: polar, 500 km).

    Satellite k has mean anomaly ``phase_deg + 360 k / N`` at the epoch.
    """
    if int(n_satellites) < 1:
        raise OrbitError(f"n_satellites: {n_satellites} must be at least 1")
    check_id_prefix(id_prefix)
    epoch = _epoch(epoch_utc)
    detail = f"polar_ring {n_satellites} @ {altitude_m / 1e3:g} km, i={inclination_deg:g} deg"
    return [
        Satellite(f"{id_prefix}_{k:02d}",
                  circular_satrec(first_satnum + k, epoch, altitude_m, inclination_deg, raan_deg,
                                  phase_deg + 360.0 * k / n_satellites),
                  SOURCE_SYNTHETIC, detail)
        for k in range(int(n_satellites))
    ]


def walker(pattern: str, total: int, planes: int, phasing: int, altitude_m: float,
           inclination_deg: float, epoch_utc: str, raan_deg: float = 0.0, phase_deg: float = 0.0,
           id_prefix: str = "walker", first_satnum: int = 91000) -> list[Satellite]:
    """A Walker constellation i: T/P/F, ``pattern`` ``"delta"`` (planes over 360 deg of RAAN)
    or ``"star"`` (planes over 180 deg).

    Plane p has RAAN ``raan_deg + p * spread / P``; satellite s of plane p has mean anomaly
    ``phase_deg + 360 s / (T/P) + 360 F p / T``.
    """
    if pattern not in ("delta", "star"):
        raise OrbitError(f"pattern: {pattern!r} is not 'delta' or 'star'")
    total, planes, phasing = int(total), int(planes), int(phasing)
    if total < 1 or planes < 1 or total % planes:
        raise OrbitError(f"total/planes: T={total} must be a positive multiple of P={planes}")
    if not 0 <= phasing < planes:
        raise OrbitError(f"phasing: F={phasing} must be in 0..P-1={planes - 1}")
    check_id_prefix(id_prefix)
    epoch = _epoch(epoch_utc)
    spread = 360.0 if pattern == "delta" else 180.0
    per_plane = total // planes
    detail = (f"walker_{pattern} {inclination_deg:g}: {total}/{planes}/{phasing} "
              f"@ {altitude_m / 1e3:g} km")
    sats = []
    for p in range(planes):
        for s in range(per_plane):
            k = p * per_plane + s
            ma = phase_deg + 360.0 * s / per_plane + 360.0 * phasing * p / total
            sats.append(Satellite(
                f"{id_prefix}_{p:02d}_{s:02d}",
                circular_satrec(first_satnum + k, epoch, altitude_m, inclination_deg,
                                raan_deg + spread * p / planes, ma),
                SOURCE_SYNTHETIC, detail))
    return sats


# ------------------------------------------------------------------------ propagation

@dataclass
class ConstellationState:
    """States of every satellite at one or more instants.

    Arrays have shape ``(n_satellites, 3)`` for one instant, ``(n_satellites, n_times, 3)``
    (and ``(n_satellites, n_times)`` for scalars) for several.
    """

    ids: list[str]
    position_ecef_m: np.ndarray
    velocity_ecef_mps: np.ndarray
    latitude_rad: np.ndarray
    longitude_rad: np.ndarray
    altitude_m: np.ndarray
    ok: np.ndarray  # False where SGP4 reported an error (decayed orbit, ...)


class Constellation:
    """Propagate many satellites at once with SGP4 and express them in ITRS (ECEF)."""

    def __init__(self, satellites: list[Satellite]):
        ids = [s.id for s in satellites]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise OrbitError(f"duplicate satellite ids: {', '.join(dup)}")
        if not satellites:
            raise OrbitError("the constellation has no satellites")
        self.satellites = list(satellites)
        self.ids = ids
        self.timescale = timescale()
        self._array = SatrecArray([s.satrec for s in satellites])

    def __len__(self) -> int:
        return len(self.satellites)

    def at(self, t) -> ConstellationState:
        """States at Skyfield time ``t`` (scalar or array)."""
        scalar = np.ndim(t.whole) == 0
        whole = np.atleast_1d(t.whole).astype(float)
        fraction = np.atleast_1d(t.tai_fraction - t._leap_seconds() / 86400.0).astype(float)
        err, r_km, v_kmps = self._array.sgp4(whole, fraction)   # (n_sat, n_t, 3) in TEME
        m = itrs.rotation_at(t)                                 # ICRS -> ITRS
        m = np.einsum("ij...,kj...->ik...", m, TEME.rotation_at(t))  # TEME -> ITRS
        if m.ndim == 2:
            m = m[:, :, None]
        r_m = np.einsum("ijt,stj->sti", m, r_km) * 1e3
        v_mps = np.einsum("ijt,stj->sti", m, v_kmps) * 1e3
        # ITRS rotates with the Earth: remove the frame's rotation omega x r.
        v_mps[..., 0] += ANGVEL * r_m[..., 1]
        v_mps[..., 1] -= ANGVEL * r_m[..., 0]
        lat, lon, alt = ecef_to_geodetic(r_m)
        ok = err == 0
        if scalar:
            r_m, v_mps, lat, lon, alt, ok = (a[:, 0] for a in (r_m, v_mps, lat, lon, alt, ok))
        return ConstellationState(self.ids, r_m, v_mps, lat, lon, alt, ok)
