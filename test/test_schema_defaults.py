"""The schema (core/config/schema.py) is the one home of every default: each parameter object
of the core whose fields mirror config keys takes its defaults from there. This test finds
every dataclass and NamedTuple of ``bellshadow_ros.core`` with a default on a field named like
a config key and fails on any that is not listed here with its key, or whose default differs
from the schema's (value and type)."""

import dataclasses
import importlib
import inspect
import pkgutil

import pytest

import bellshadow_ros.core as core
from bellshadow_ros.core.config import Config
from bellshadow_ros.core.earth.stations import Station

DEFAULTS = Config().model_dump()
STATION = {name: f.default for name, f in Station.model_fields.items() if not f.is_required()}


def schema_default(dotted_key):
    section, key = dotted_key.split(".")
    if section == "station":
        return STATION[key]
    return DEFAULTS[section][key]


def _station_keys(prefix, names):
    return {n: f"{prefix}.{n}" for n in names}


GROUND = ("telescope_radius_m", "detector_efficiency", "background_rate_hz",
          "dark_count_rate_hz", "elevation_mask_deg")

#: Each parameter object (module:qualname) and the config key of each field with a default.
KEYS = {
    "bellshadow_ros.core.physics.channel:Hardware": {
        **{k: f"hardware.{k}" for k in ("wavelength_m", "sat_telescope_radius_m",
                                        "sat_detector_efficiency", "eta_zenith",
                                        "source_rate_hz", "sat_dark_count_rate_hz", "air_mass")},
        "telescope_radius_m": "station_defaults.telescope_radius_m",
        "detector_efficiency": "station_defaults.detector_efficiency"},
    "bellshadow_ros.core.shadow.params:GroundEnd": _station_keys("station_defaults", GROUND),
    "bellshadow_ros.core.earth.stations:GroundStation": _station_keys(
        "station", GROUND + ("height_m", "hardware_in_the_loop")),
    "bellshadow_ros.core.graph.window:PhysicsParams": {
        "accidental_model": "bell.accidental_model"},
}
#: Fields named like a config key whose default (other than None) is not that key's, and why.
NOT_CONFIG = {
    # the ShadowParams fields are listed by core/shadow/params.CONFIG_KEYS (added below)
    "bellshadow_ros.core.earth.stations:GroundStation.setting_angles_deg":
        "the schema's None resolved: DEFAULT_SETTING_ANGLES_DEG, the Bell party B set",
    "bellshadow_ros.core.earth.stations:GroundStation.source_node":
        "the schema's None as the message's empty string (no source named)",
    "bellshadow_ros.core.graph.schedule:WindowSchedule.period_windows":
        "derived from link_emulator.test_period_s / bell.t_acq_s (not a key)",
}


def _shadow_params_keys():
    from bellshadow_ros.core.shadow.params import CONFIG_KEYS
    return {"bellshadow_ros.core.shadow.params:ShadowParams": dict(CONFIG_KEYS)}


ALL_KEYS = {**KEYS, **_shadow_params_keys()}
KEY_NAMES = set(STATION) | {k for sec in DEFAULTS.values() if isinstance(sec, dict) for k in sec}


def _defaults(cls):
    """{field: default} of a dataclass or NamedTuple (fields with a default only)."""
    if dataclasses.is_dataclass(cls):
        out = {}
        for f in dataclasses.fields(cls):
            if f.default is not dataclasses.MISSING:
                out[f.name] = f.default
            elif f.default_factory is not dataclasses.MISSING:
                out[f.name] = f.default_factory()
        return out
    return dict(getattr(cls, "_field_defaults", {}))


def _parameter_objects():
    """Every dataclass and NamedTuple defined in a module of bellshadow_ros.core."""
    found = {}
    for info in pkgutil.walk_packages(core.__path__, core.__name__ + "."):
        mod = importlib.import_module(info.name)
        for _, obj in inspect.getmembers(mod, inspect.isclass):
            if obj.__module__ != mod.__name__:
                continue
            if dataclasses.is_dataclass(obj) or hasattr(obj, "_field_defaults"):
                found[f"{obj.__module__}:{obj.__qualname__}"] = obj
    return found


OBJECTS = _parameter_objects()


def test_the_scan_finds_the_known_parameter_objects():
    assert set(ALL_KEYS) | {"bellshadow_ros.core.graph.schedule:WindowSchedule"} <= set(OBJECTS)


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_every_default_on_a_config_named_field_is_the_schemas(name):
    """A field named like a config key with a default is listed (KEYS, or NOT_CONFIG with why),
    and a listed field's default is its key's, value and type."""
    cls = OBJECTS[name]
    keys = ALL_KEYS.get(name, {})
    for field, default in _defaults(cls).items():
        if field in keys:
            want = schema_default(keys[field])
            assert default == want and type(default) is type(want), \
                f"{name}.{field} defaults to {default!r}, the schema's {keys[field]} to {want!r}"
        else:
            # None restates no value (a per-call quantity not given, e.g. budget.Ends's)
            assert default is None or field not in KEY_NAMES \
                or f"{name}.{field}" in NOT_CONFIG, \
                f"{name}.{field} = {default!r} is named like a config key: take its default " \
                f"from the schema and list it in KEYS"
    for field, key in keys.items():        # each listed field has a default and a real key
        assert field in _defaults(cls), f"{name}.{field}: no default"
        schema_default(key)


def test_the_default_hardware_is_the_hardware_of_a_config_that_sets_nothing(tmp_path):
    from bellshadow_ros.core.config import load_config
    from bellshadow_ros.core.physics.channel import Hardware, hardware_from_config
    path = tmp_path / "c.yaml"
    path.write_text("constellation: {synthetic: [{kind: polar_ring}]}\n")
    assert hardware_from_config(load_config(str(path))) == Hardware()


def test_station_defaults_set_the_ground_hardware(tmp_path):
    """hardware_from_config takes the ground telescope and detectors from station_defaults
    (ShadowParams.from_config no longer patches them in)."""
    from bellshadow_ros.core.config import load_config
    from bellshadow_ros.core.physics.channel import hardware_from_config
    from bellshadow_ros.core.shadow.params import ShadowParams
    path = tmp_path / "c.yaml"
    path.write_text("constellation: {synthetic: [{kind: polar_ring}]}\n"
                    "station_defaults: {telescope_radius_m: 0.5, detector_efficiency: 0.7}\n")
    cfg = load_config(str(path))
    hw = hardware_from_config(cfg)
    assert (hw.telescope_radius_m, hw.detector_efficiency) == (0.5, 0.7)
    assert ShadowParams.from_config(cfg).hardware == hw


def test_the_background_rate_has_one_home():
    """1e3 Hz is the station schema's; no parameter object of the physics carries its own."""
    from bellshadow_ros.core.physics import scenarios
    from bellshadow_ros.core.physics.channel import Hardware
    assert "background_rate_hz" not in Hardware.__dataclass_fields__
    assert "dark_count_rate_hz" not in Hardware.__dataclass_fields__
    b = scenarios.single_downlink(6e5, 0.3)
    explicit = scenarios.single_downlink(6e5, 0.3, Hardware(), STATION["background_rate_hz"],
                                         STATION["dark_count_rate_hz"])
    assert b.noise_b_hz == explicit.noise_b_hz


def _config(tmp_path, text=""):
    from bellshadow_ros.core.config import load_config
    path = tmp_path / "c.yaml"
    path.write_text("constellation: {synthetic: [{kind: polar_ring}]}\n" + text)
    return load_config(str(path))


@pytest.mark.parametrize("t_acq_s", [1.5e-3, 1.0000000004e-3, 0.012345678])
def test_the_acquisition_time_has_one_home(tmp_path, t_acq_s):
    """bell.t_acq_s in whole ns is the schedule's; a window's physics reads it there (no field
    of its own) and a config's shadows take the same value."""
    from bellshadow_ros.core.graph.schedule import schedule_from_config
    from bellshadow_ros.core.graph.window import PhysicsParams
    from bellshadow_ros.core.shadow.params import ShadowParams
    cfg = _config(tmp_path, f"bell: {{t_acq_s: {t_acq_s!r}}}\n")
    sched = schedule_from_config(cfg)
    assert sched.t_acq_ns == round(t_acq_s * 1e9)
    assert "t_acq_s" not in {f.name for f in dataclasses.fields(PhysicsParams)}
    assert PhysicsParams.from_config(cfg).t_acq_s == sched.t_acq_s
    assert ShadowParams.from_config(cfg).t_acq_s == sched.t_acq_s
    if t_acq_s != 1.0000000004e-3:        # a value in whole ns is kept as written
        assert sched.t_acq_s == t_acq_s


def test_the_schedule_rule_is_the_same_at_load_and_in_the_schedule(tmp_path):
    """One rule (config.crossref.period_windows): loading refuses what the schedule refuses,
    with the same words."""
    from bellshadow_ros.core.config import ConfigError
    from bellshadow_ros.core.config.crossref import period_windows
    from bellshadow_ros.core.graph.schedule import WindowSchedule
    bell = "bell: {n_runs: 3, t_acq_s: 0.1}\n"
    cfg = _config(tmp_path, bell + "link_emulator: {test_period_s: 0.3}\n")
    assert WindowSchedule.from_config(cfg, 0).period_windows == period_windows(cfg) == 3
    cfg["link_emulator"]["test_period_s"] = 0.2
    with pytest.raises(ValueError) as in_schedule:
        WindowSchedule.from_config(cfg, 0)
    with pytest.raises(ConfigError) as at_load:
        _config(tmp_path, bell + "link_emulator: {test_period_s: 0.2}\n")
    assert str(at_load.value).endswith(": " + str(in_schedule.value))
    assert "link_emulator.test_period_s: 0.2 s is shorter" in str(in_schedule.value)


def test_the_shard_is_a_typed_value_parsed_at_load(tmp_path):
    """The schema returns a Shard (not its text): from a file, the default and a parameter;
    the JSON schema and the parameter file carry its text."""
    from bellshadow_ros.core.config import check_value, json_schema
    from bellshadow_ros.core.config.params import parameter_specs, with_parameters
    from bellshadow_ros.core.shard import WHOLE, Shard
    assert _config(tmp_path)["shard"] == WHOLE and DEFAULTS["shard"] == WHOLE
    cfg = _config(tmp_path, "shard: ' 2 / 3 '\n")
    assert cfg["shard"] == Shard(2, 3) and isinstance(cfg["shard"], Shard)
    assert check_value("shard", "1/2") == Shard(1, 2)
    assert with_parameters(cfg, {"shard": "3/3"})["shard"] == Shard(3, 3)
    spec = next(s for s in parameter_specs(cfg, "link_emulator") if s.name == "shard")
    assert (spec.kind, spec.value) == ("string", "2/3")
    assert json_schema()["properties"]["shard"]["default"] == "1/1"


def test_the_shadow_settings_default_to_the_schemas_key_settings():
    """bell.key_settings (true): CHSH and key settings, ShadowParams' default too."""
    from bellshadow_ros.core.physics.bell import Settings
    from bellshadow_ros.core.shadow.params import ShadowParams
    assert DEFAULTS["bell"]["key_settings"] is True
    assert ShadowParams().bell_settings == Settings.qkd()
    assert ShadowParams(key_settings=False).bell_settings == Settings.chsh()


CHECKED = ("bellshadow_ros.core.physics.channel:Hardware",
           "bellshadow_ros.core.shadow.params:GroundEnd",
           "bellshadow_ros.core.shadow.params:ShadowParams")


def _range_cases():
    """(object, field, lo, hi, choices) of every listed field of the checked objects."""
    from bellshadow_ros.core.config.load import _adapter
    from bellshadow_ros.core.fields import choices_of, value_range
    for name in CHECKED:
        for field, key in ALL_KEYS[name].items():
            _, tp = _adapter(key)
            yield pytest.param(name, field, *value_range(tp), choices_of(tp),
                               id=f"{name.split(':')[1]}.{field}")


@pytest.mark.parametrize("name, field, lo, hi, choices", list(_range_cases()))
def test_every_range_of_a_parameter_object_is_the_schemas(name, field, lo, hi, choices):
    """The ranges and choices too have one home: a parameter object takes the schema's bounds
    and refuses a value just outside them (ValueError naming the field), as a config file's
    loading does; it restates none of its own."""
    cls = OBJECTS[name]
    bad = []
    if choices:
        bad.append("no_such_choice")
    for bound, step in ((lo, -1), (hi, +1)):
        if bound is None:
            continue
        cls(**{field: bound})          # the bound itself is taken
        bad.append(bound + step * max(abs(bound) * 1e-6, 1e-300)
                   if isinstance(bound, float) else bound + step)
    for value in bad:
        with pytest.raises(ValueError, match=f"^{field}: "):
            cls(**{field: value})
