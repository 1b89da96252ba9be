"""What a shadow depends on besides geometry: :class:`ShadowParams` and each ground end's
:class:`GroundEnd` (SI units; the names are the config's, docs/physics.md §5, §6)."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..physics import channel
from ..physics.bell import Settings


@dataclass(frozen=True)
class GroundEnd:
    """Receiving hardware and noise of a ground end (a grid cell or a station)."""

    telescope_radius_m: float = 0.60
    detector_efficiency: float = 0.5
    background_rate_hz: float = 1e3
    dark_count_rate_hz: float = 100.0
    elevation_mask_deg: float = 0.0

    @classmethod
    def from_station(cls, st) -> "GroundEnd":
        """The ground end of a :class:`~..earth.stations.GroundStation` (or any object or
        mapping with these fields, e.g. the config's ``station_defaults``)."""
        get = st.get if isinstance(st, dict) else lambda k: getattr(st, k)
        return cls(**{k: get(k) for k in cls.__dataclass_fields__})


#: Shadow engines (:attr:`ShadowParams.engine`, docs/physics.md §4.1).
MONTE_CARLO = "monte_carlo"
TABULATED = "tabulated"
ASYMPTOTIC = "asymptotic"
ENGINES = (MONTE_CARLO, TABULATED, ASYMPTOTIC)

#: Sky-background models at the ground (:attr:`ShadowParams.background_model`, config
#: ``background.model``): ``"constant"``, every end's ``background_rate_hz``; ``"sun"``, that
#: rate at night rising to ``day_background_rate_hz`` with the Sun's elevation at the end
#: (:func:`..physics.noise.background_from_sun_hz`).
CONSTANT_BACKGROUND = "constant"
SUN_BACKGROUND = "sun"
BACKGROUND_MODELS = (CONSTANT_BACKGROUND, SUN_BACKGROUND)

#: Readings of the constellation shadow (:attr:`ShadowParams.constellation_reading`,
#: docs/physics.md §5.5): ``"connectivity"``, a cell passes when it and the reference each
#: pass a single-downlink test with satellites joined by space links (the paper's figure);
#: ``"swap_test"``, a connected cell must also pass the end-to-end swap test over its route.
CONNECTIVITY = "connectivity"
SWAP_TEST = "swap_test"
CONSTELLATION_READINGS = (CONNECTIVITY, SWAP_TEST)

#: Quantities a shadow request may set (:meth:`ShadowParams.overridden`), and the config key
#: whose type and range they take.
OVERRIDABLE = {
    "t_acq_s": "bell.t_acq_s",
    "n_runs": "bell.n_runs",
    "n_sigma": "bell.n_sigma",
    "accidental_model": "bell.accidental_model",
    "background_rate_hz": "station_defaults.background_rate_hz",
    "dark_count_rate_hz": "station_defaults.dark_count_rate_hz",
    "swap_probability": "shadow.swap_probability",
}


@dataclass(frozen=True)
class ShadowParams:
    """Everything a shadow depends on besides geometry; SI units.

    ``hardware``: satellite side and source (its ground ``telescope_radius_m`` and
    ``detector_efficiency`` are replaced by each ground end's); ``ground``: the grid cells'
    :class:`GroundEnd`; ``sat_background_rate_hz`` / ``sat_dark_count_rate_hz``: noise at the
    satellite's receiving telescope / detectors.
    ``settings`` None: :meth:`Settings.chsh` (``qber`` always uses :meth:`Settings.qkd`).
    ``max_elements``: bound on table entries (cells x runs x table size) held at once.
    ``skip_below_probability``: pairs whose chance of passing is provably below it are not sampled
    (:func:`pass_probability_bound`; they fail, with ``sampled`` False and S NaN).
    ``pairs_per_task``: the (satellite, cell) pairs of a snapshot are evaluated in tasks of
    about this many, each with its own generator spawned from the caller's, so a shadow does
    not depend on ``workers``, the number of processes the tasks run in (1: this one).
    ``engine``: ``"monte_carlo"`` draws every cell's tables and tests them;
    ``"tabulated"`` draws each cell's verdict from its exact pass probability
    (:mod:`.tabulated`; same law, no S per cell); ``"asymptotic"`` gives the verdict of
    the expected counts (S = 4 c, sigma from the expected coincidences: no finite-statistics
    law; for quick scans, labelled so in every output).
    ``constellation_reading`` (:data:`CONSTELLATION_READINGS`) and ``space_links`` (False: no
    satellite-satellite links, a cell connects only through the reference's own satellite)
    shape the constellation shadow (docs/physics.md §5.5).
    ``background_model`` (:data:`BACKGROUND_MODELS`): with ``"sun"`` every ground end's
    background is its ``background_rate_hz`` at night and ``day_background_rate_hz`` by day,
    from the Sun's elevation there (``sun_direction_ecef``, the unit vector to the Sun: set for
    each instant by :func:`.engine.compute_shadows`).
    """

    hardware: channel.Hardware = channel.Hardware()
    ground: GroundEnd = GroundEnd()
    sat_background_rate_hz: float = 0.0
    sat_dark_count_rate_hz: float = 100.0
    t_acq_s: float = 1e-3
    n_runs: int = 30
    n_sigma: float = 1.0
    coincidence_window_s: float = 1e-9
    accidental_model: str = "physical"
    settings: Settings | None = None
    swap_probability: float = 0.9
    qber_max: float = 0.11
    qber_min_key_coincidences: int = 1
    qcs_n_min: float = 30.0
    qcs_target_s: float = 1e-9
    atmosphere_margin_m: float = 100e3
    max_elements: int = 1 << 22
    skip_below_probability: float = 1e-12
    pairs_per_task: int = 4096
    workers: int = 1
    engine: str = MONTE_CARLO
    constellation_reading: str = SWAP_TEST
    space_links: bool = True
    background_model: str = CONSTANT_BACKGROUND
    day_background_rate_hz: float = 1e5
    sun_direction_ecef: tuple | None = None

    def __post_init__(self):
        for name in ("t_acq_s", "coincidence_window_s", "qcs_target_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        for name in ("sat_background_rate_hz", "sat_dark_count_rate_hz", "n_sigma", "qcs_n_min"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if not (0.0 <= self.swap_probability <= 1.0):
            raise ValueError(f"swap_probability must be in [0, 1], got {self.swap_probability!r}")
        if int(self.n_runs) != self.n_runs or self.n_runs < 2:
            raise ValueError(f"n_runs must be a whole number >= 2, got {self.n_runs!r}")
        if self.max_elements < 1:
            raise ValueError("max_elements must be >= 1")
        if self.engine not in ENGINES:
            raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {self.engine!r}")
        if self.engine in (TABULATED, ASYMPTOTIC):
            from .tabulated import chsh_terms
            try:
                chsh_terms(self.bell_settings)
            except ValueError as e:
                raise ValueError(f"engine {self.engine}: {e}; use the {MONTE_CARLO} engine") \
                    from None
        if self.background_model not in BACKGROUND_MODELS:
            raise ValueError(f"background_model must be one of {', '.join(BACKGROUND_MODELS)}, "
                             f"got {self.background_model!r}")
        if not (np.isfinite(self.day_background_rate_hz) and self.day_background_rate_hz >= 0):
            raise ValueError("day_background_rate_hz must be a finite number >= 0, got "
                             f"{self.day_background_rate_hz!r}")
        if self.constellation_reading not in CONSTELLATION_READINGS:
            raise ValueError(f"constellation_reading must be one of "
                             f"{', '.join(CONSTELLATION_READINGS)}, "
                             f"got {self.constellation_reading!r}")
        if not isinstance(self.space_links, (bool, np.bool_)):
            raise ValueError(f"space_links must be true or false, got {self.space_links!r}")
        for name in ("pairs_per_task", "workers"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise ValueError(f"{name} must be a whole number >= 1, got {v!r}")

    @property
    def bell_settings(self) -> Settings:
        return Settings.chsh() if self.settings is None else self.settings

    def with_(self, **kw) -> "ShadowParams":
        """A copy with fields replaced; ``background_rate_hz``, ``dark_count_rate_hz``,
        ``telescope_radius_m``, ``detector_efficiency``, ``elevation_mask_deg`` set the
        grid's :class:`GroundEnd`."""
        gkeys = {k: kw.pop(k) for k in list(kw) if k in GroundEnd.__dataclass_fields__}
        out = replace(self, **kw)
        if gkeys:
            out = replace(out, ground=replace(out.ground, **gkeys))
        return out

    def overridden(self, **values) -> "ShadowParams":
        """A copy with quantities of :data:`OVERRIDABLE` replaced, each checked against its
        config key's type and range first (ValueError naming the quantity).  A dark-count rate
        applies to the grid's detectors and the satellite's alike."""
        from ..config import check_value
        checked = {}
        for name, value in values.items():
            if name not in OVERRIDABLE:
                raise ValueError(f"{name}: not a quantity a shadow request can set "
                                 f"(known: {', '.join(OVERRIDABLE)})")
            checked[name] = check_value(OVERRIDABLE[name], value)
        if "dark_count_rate_hz" in checked:
            checked["sat_dark_count_rate_hz"] = checked["dark_count_rate_hz"]
        return self.with_(**checked)

    def with_ground(self, end: GroundEnd) -> "ShadowParams":
        """A copy whose grid cells have the hardware and noise of ``end``."""
        return replace(self, ground=end)

    @classmethod
    def from_config(cls, cfg: dict) -> "ShadowParams":
        """From a loaded project config: ``hardware``, ``station_defaults``, ``bell``,
        ``links`` and ``shadow`` sections."""
        sd = cfg["station_defaults"]
        hw = replace(channel.hardware_from_config(cfg), telescope_radius_m=sd["telescope_radius_m"],
                     detector_efficiency=sd["detector_efficiency"])
        b, s = cfg["bell"], cfg["shadow"]
        same = ("swap_probability", "qber_max", "qber_min_key_coincidences", "qcs_n_min",
                "qcs_target_s", "max_elements", "skip_below_probability", "pairs_per_task",
                "workers", "engine", "constellation_reading")
        return cls(
            hardware=hw, ground=GroundEnd.from_station(sd),
            sat_background_rate_hz=cfg["hardware"]["sat_background_rate_hz"],
            sat_dark_count_rate_hz=cfg["hardware"]["sat_dark_count_rate_hz"],
            t_acq_s=b["t_acq_s"], n_runs=b["n_runs"], n_sigma=b["n_sigma"],
            coincidence_window_s=b["coincidence_window_s"], accidental_model=b["accidental_model"],
            settings=Settings.qkd() if b["key_settings"] else Settings.chsh(),
            atmosphere_margin_m=cfg["links"]["atmosphere_margin_m"],
            space_links=bool(cfg["links"]["space_links"]),
            background_model=cfg["background"]["model"],
            day_background_rate_hz=cfg["background"]["day_rate_hz"],
            **{k: s[k] for k in same})

