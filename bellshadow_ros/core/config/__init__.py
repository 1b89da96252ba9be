"""Project configuration: one YAML file, validated at load against a declared schema.

The schema (:mod:`.schema`, pydantic v2 models) is the one home of every key's type, default,
unit (in the key's name and its description) and range; choices that live elsewhere in the core
(scenario names, accidental and air-mass models, grid kinds) are imported from there. Unknown
keys, wrong types and out-of-range values are refused with a :class:`ConfigError` that names the
file and the dotted key (``config/default.yaml: ground_stations[2].latitude_deg: 95.0 is above
the maximum 90``).

* :func:`load_config` returns plain dicts with every default filled in, and paths (TLE files,
  station lists) made absolute relative to the config file. No input hurts it: files are
  bounded in size, depth and values and YAML aliases are refused (:mod:`.limits`,
  :mod:`.yamlread`), echoed values are cut short, and the keys that name other things
  (stations, satellites, nodes) are checked against them (:mod:`.crossref`).
* :func:`check_recording` refuses to start a recording over an existing bag
  (``recorder.bag_path``): ``bellshadow check``, ``bellshadow launch`` and the recorder node.
* :func:`check_value` validates one value against the schema of a dotted key, for requests
  that carry configuration values at run time (the shadow node's ComputeShadow)::

      check_value("bell.t_acq_s", -1.0)   # ConfigError: t_acq_s: -1.0 is below the minimum 1e-06
      check_value("bell.n_runs", 30.0)    # -> 30

* :func:`defaults_yaml` and :func:`json_schema_text` are what ``bellshadow config --defaults``
  and ``bellshadow config --json-schema`` print (:mod:`.emit`); the JSON Schema is committed as
  ``config/bellshadow.schema.json`` for editors.

Nothing here imports rclpy or rerun.
"""

from .crossref import check_recording
from .emit import defaults_yaml, json_schema, json_schema_text
from .errors import ConfigError
from .load import check_value, load_config, read_yaml
from .schema import NODE_NAMES, RECORDER_MODES, STATION_REQUIRED, Config, Station, StationDefaults

__all__ = [
    "Config", "ConfigError", "NODE_NAMES", "RECORDER_MODES", "STATION_REQUIRED", "Station",
    "StationDefaults", "check_recording", "check_value", "defaults_yaml", "json_schema",
    "json_schema_text", "load_config", "read_yaml",
]
