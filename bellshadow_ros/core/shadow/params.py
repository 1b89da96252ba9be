"""What a shadow depends on besides geometry: :class:`ShadowParams` and each ground end's
:class:`GroundEnd` (SI units; the names are the config's, docs/physics.md §5, §6)."""
from __future__ import annotations

from dataclasses import dataclass, replace

from ..config.crossref import acquisition_ns
from ..config.load import check_value
from ..config.schema import Config
from ..physics import channel
from ..physics.bell import Settings
from ..physics.scenarios import (  # noqa: F401 - named here too, documented below
    ASYMPTOTIC,
    BACKGROUND_MODELS,
    CONNECTIVITY,
    CONSTANT_BACKGROUND,
    CONSTELLATION_READINGS,
    ENGINES,
    MONTE_CARLO,
    SUN_BACKGROUND,
    SWAP_TEST,
    TABULATED,
    verdict_n_sigma,
)
from ..units import NS_PER_S
from .terms import chsh_terms

#: Every configuration key's default (:class:`..config.schema.Config`, the one home of every
#: default): the defaults of :class:`GroundEnd` and :class:`ShadowParams` are read from it.
SCHEMA_DEFAULTS = Config().model_dump()


def schema_default(dotted_key: str):
    """The schema's default of ``dotted_key``, e.g. ``"links.space_links"``."""
    value = SCHEMA_DEFAULTS
    for part in dotted_key.split("."):
        value = value[part]
    return value


#: The config key of each :class:`ShadowParams` field that has one (its default is that key's).
CONFIG_KEYS = {
    "sat_background_rate_hz": "hardware.sat_background_rate_hz",
    "sat_dark_count_rate_hz": "hardware.sat_dark_count_rate_hz",
    "t_acq_s": "bell.t_acq_s",
    "n_runs": "bell.n_runs",
    "n_sigma": "bell.n_sigma",
    "coincidence_window_s": "bell.coincidence_window_s",
    "accidental_model": "bell.accidental_model",
    "key_settings": "bell.key_settings",
    **{k: f"shadow.{k}" for k in (
        "swap_probability", "qber_max", "qber_min_key_coincidences", "qcs_n_min",
        "qcs_target_s", "max_elements", "skip_below_probability", "pairs_per_task", "workers",
        "engine", "constellation_reading")},
    "atmosphere_margin_m": "links.atmosphere_margin_m",
    "space_links": "links.space_links",
    "background_model": "background.model",
    "day_background_rate_hz": "background.day_rate_hz",
}


def _default(name: str):
    return schema_default(CONFIG_KEYS[name])


def _ground(name: str):
    return schema_default(f"station_defaults.{name}")


@dataclass(frozen=True)
class GroundEnd:
    """Receiving hardware and noise of a ground end (a grid cell or a station); defaults and
    ranges: the schema's ``station_defaults`` (a value outside them: ValueError naming it)."""

    telescope_radius_m: float = _ground("telescope_radius_m")
    detector_efficiency: float = _ground("detector_efficiency")
    background_rate_hz: float = _ground("background_rate_hz")
    dark_count_rate_hz: float = _ground("dark_count_rate_hz")
    elevation_mask_deg: float = _ground("elevation_mask_deg")

    def __post_init__(self):
        for name in self.__dataclass_fields__:   # as the schema's station_defaults take it
            check_value(f"station_defaults.{name}", getattr(self, name), name)

    @classmethod
    def from_station(cls, st) -> "GroundEnd":
        """The ground end of a :class:`~..earth.stations.GroundStation` (or any object or
        mapping with these fields, e.g. the config's ``station_defaults``)."""
        get = st.get if isinstance(st, dict) else lambda k: getattr(st, k)
        return cls(**{k: get(k) for k in cls.__dataclass_fields__})


# Shadow engines (:attr:`ShadowParams.engine`, docs/physics.md §4.1): ENGINES.
#
# Sky-background models at the ground (:attr:`ShadowParams.background_model`, config
# ``background.model``): ``"constant"``, every end's ``background_rate_hz``; ``"sun"``, that
# rate at night rising to ``day_background_rate_hz`` with the Sun's elevation at the end
# (:func:`..physics.noise.background_from_sun_hz`): BACKGROUND_MODELS.
#
# Readings of the constellation shadow (:attr:`ShadowParams.constellation_reading`,
# docs/physics.md §5.5): ``"connectivity"``, a cell passes when it and the reference each
# pass a single-downlink test with satellites joined by space links (the paper's figure);
# ``"swap_test"``, a connected cell must also pass the end-to-end swap test over its route:
# CONSTELLATION_READINGS. The names live in :mod:`..physics.scenarios`.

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
    """Everything a shadow depends on besides geometry; SI units. Each default and range is
    the schema's (:data:`CONFIG_KEYS`; a value outside: ValueError naming it);
    ``hardware``: the schema's ``hardware`` section with the
    ``station_defaults`` telescope and detectors, as :meth:`from_config` makes it.

    ``hardware``: satellite side and source (its ground ``telescope_radius_m`` and
    ``detector_efficiency`` are replaced by each ground end's); ``ground``: the grid cells'
    :class:`GroundEnd`; ``sat_background_rate_hz`` / ``sat_dark_count_rate_hz``: noise at the
    satellite's receiving telescope / detectors.
    ``key_settings``: the setting choice, :meth:`Settings.qkd` (CHSH and key settings) or
    :meth:`Settings.chsh`; ``settings``, when given, replaces it (``qber`` always uses
    :meth:`Settings.qkd`): :attr:`bell_settings`.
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
    sat_background_rate_hz: float = _default("sat_background_rate_hz")
    sat_dark_count_rate_hz: float = _default("sat_dark_count_rate_hz")
    t_acq_s: float = _default("t_acq_s")
    n_runs: int = _default("n_runs")
    n_sigma: float = _default("n_sigma")
    coincidence_window_s: float = _default("coincidence_window_s")
    accidental_model: str = _default("accidental_model")
    key_settings: bool = _default("key_settings")
    settings: Settings | None = None
    swap_probability: float = _default("swap_probability")
    qber_max: float = _default("qber_max")
    qber_min_key_coincidences: int = _default("qber_min_key_coincidences")
    qcs_n_min: float = _default("qcs_n_min")
    qcs_target_s: float = _default("qcs_target_s")
    atmosphere_margin_m: float = _default("atmosphere_margin_m")
    max_elements: int = _default("max_elements")
    skip_below_probability: float = _default("skip_below_probability")
    pairs_per_task: int = _default("pairs_per_task")
    workers: int = _default("workers")
    engine: str = _default("engine")
    constellation_reading: str = _default("constellation_reading")
    space_links: bool = _default("space_links")
    background_model: str = _default("background_model")
    day_background_rate_hz: float = _default("day_background_rate_hz")
    sun_direction_ecef: tuple | None = None

    def __post_init__(self):
        # every value with a config key as the schema takes it: its ranges are the only ones
        for name, key in CONFIG_KEYS.items():
            check_value(key, getattr(self, name), name)
        if self.engine in (TABULATED, ASYMPTOTIC):
            try:
                chsh_terms(self.bell_settings)
            except ValueError as e:
                raise ValueError(f"engine {self.engine}: {e}; use the {MONTE_CARLO} engine") \
                    from None

    @property
    def bell_settings(self) -> Settings:
        """The setting choice of the Bell tests: ``settings``, or by ``key_settings``
        :meth:`Settings.qkd` / :meth:`Settings.chsh`."""
        if self.settings is not None:
            return self.settings
        return Settings.qkd() if self.key_settings else Settings.chsh()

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
        checked = {}
        for name, value in values.items():
            if name not in OVERRIDABLE:
                raise ValueError(f"{name}: not a quantity a shadow request can set "
                                 f"(known: {', '.join(OVERRIDABLE)})")
            checked[name] = check_value(OVERRIDABLE[name], value)
        if "dark_count_rate_hz" in checked:
            checked["sat_dark_count_rate_hz"] = checked["dark_count_rate_hz"]
        return self.with_(**checked)

    def for_scenario(self, scenario: str) -> "ShadowParams":
        """The parameters ``scenario``'s verdicts are drawn with: ``n_sigma`` by
        :func:`..physics.scenarios.verdict_n_sigma` (the QCS secure shadow at 1 sigma), the
        rest as they are. The entry points (:func:`.engine.compute_shadows`,
        :func:`.series.pair_series`) apply it once; what they call reads ``n_sigma``."""
        n_sigma = verdict_n_sigma(scenario, self.n_sigma)
        return self if n_sigma == self.n_sigma else replace(self, n_sigma=n_sigma)

    def with_ground(self, end: GroundEnd) -> "ShadowParams":
        """A copy whose grid cells have the hardware and noise of ``end``."""
        return replace(self, ground=end)

    @classmethod
    def from_config(cls, cfg: dict) -> "ShadowParams":
        """From a loaded project config: ``hardware``, ``station_defaults``, ``bell``,
        ``links`` and ``shadow`` sections; ``t_acq_s`` is the windows' length
        (:func:`..config.crossref.acquisition_ns`, the live graph's)."""
        sd = cfg["station_defaults"]
        hw = channel.hardware_from_config(cfg)

        def value(dotted_key):
            section, key = dotted_key.split(".")
            return cfg[section][key]
        values = {name: value(key) for name, key in CONFIG_KEYS.items()}
        values["t_acq_s"] = acquisition_ns(cfg) / NS_PER_S
        return cls(hardware=hw, ground=GroundEnd.from_station(sd), **values)
