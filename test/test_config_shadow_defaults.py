"""The schema is the one home of every default: ShadowParams and GroundEnd (the shadows' own
parameters, core/shadow/params.py) take theirs from it, and agree with a loaded config."""

import dataclasses

import pytest

from bellshadow_ros.core.config import Config, StationDefaults, load_config
from bellshadow_ros.core.physics.bell import Settings
from bellshadow_ros.core.shadow.params import CONFIG_KEYS, GroundEnd, ShadowParams

DEFAULTS = Config().model_dump()


def schema_default(dotted_key):
    section, key = dotted_key.split(".")
    return DEFAULTS[section][key]


def test_space_links_defaults_to_the_schemas_false():
    """The finding: the schema said false, ShadowParams said true."""
    assert Config.model_fields["links"].default_factory().space_links is False
    assert ShadowParams().space_links is False


@pytest.mark.parametrize("name", sorted(CONFIG_KEYS))
def test_every_shared_field_defaults_to_its_schema_key(name):
    value = getattr(ShadowParams(), name)
    assert value == schema_default(CONFIG_KEYS[name]) and type(value) is \
        type(schema_default(CONFIG_KEYS[name])), (name, CONFIG_KEYS[name])


def test_every_field_with_a_config_key_is_listed():
    """A ShadowParams field named like a key of the sections it reads is in CONFIG_KEYS (so a
    new field with a config key cannot keep a default of its own unnoticed)."""
    sections = ("hardware", "bell", "links", "background", "shadow")
    keys = {k for s in sections for k in DEFAULTS[s]}
    fields = {f.name for f in dataclasses.fields(ShadowParams)}
    assert {f for f in fields if f in keys} <= set(CONFIG_KEYS)
    for name, key in CONFIG_KEYS.items():   # each names a real key and a real field
        assert name in fields and key.split(".")[1] in DEFAULTS[key.split(".")[0]], name


def test_ground_end_defaults_are_the_station_defaults():
    sd = StationDefaults().model_dump()
    for f in dataclasses.fields(GroundEnd):
        assert getattr(GroundEnd(), f.name) == sd[f.name], f.name


def test_default_params_are_those_of_a_config_that_sets_nothing(tmp_path):
    """ShadowParams() is ShadowParams.from_config of a file with no key of its sections, the
    Bell settings included (bell.key_settings: true, CHSH and key settings)."""
    path = tmp_path / "c.yaml"
    path.write_text("constellation: {synthetic: [{kind: polar_ring}]}\n")
    cfg = load_config(str(path))
    assert ShadowParams.from_config(cfg) == ShadowParams()
    assert ShadowParams().bell_settings == Settings.qkd()


def test_key_settings_choose_the_bell_settings(tmp_path):
    """bell.key_settings false: CHSH settings only, from a config and as a field alike; given
    settings replace the choice."""
    path = tmp_path / "c.yaml"
    path.write_text("constellation: {synthetic: [{kind: polar_ring}]}\n"
                    "bell: {key_settings: false}\n")
    p = ShadowParams.from_config(load_config(str(path)))
    assert p == ShadowParams(key_settings=False) and p.bell_settings == Settings.chsh()
    odd = Settings.chsh(angles_b_deg=(-20.0, 20.0))
    assert ShadowParams(settings=odd).bell_settings == odd
