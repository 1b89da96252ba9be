"""The limits on what a configuration file may hold, in one place.

Past them a file is refused with a one-line :class:`.errors.ConfigError` that names it, before
any work is done, so that no input can make ``load_config`` (``bellshadow check``, every node)
hang, use gigabytes or print a huge message. Limits that belong to the data they guard are
defined with it and named here: TLE files (``earth/orbits.py``), the ROS time range
(``earth/time.py``), echoed values (``fields.py``). YAML aliases (``*name``) are refused
altogether (:mod:`.yamlread`): no "billion laughs" expansion.
"""

from ..earth.orbits import ID_PREFIX_PATTERN, MAX_TLE_FILE_BYTES, MAX_TLE_NAME
from ..earth.time import ROS_TIME_MAX_UTC, ROS_TIME_MIN_UTC
from ..fields import MAX_ECHO

#: Largest configuration or ground-station file read, bytes.
MAX_CONFIG_BYTES = 1024 * 1024
#: Deepest nesting of mappings and lists in a YAML file (the schema needs 4).
MAX_YAML_DEPTH = 32
#: Most values (scalars, mappings, lists) in one YAML file: loading stays well under a second.
MAX_YAML_NODES = 100_000
#: Longest number written in a YAML file, characters (a larger one is out of every range).
MAX_NUMBER_CHARS = 1000
#: Most cells of a shadow grid (``shadow.grid_step_deg``, ``grid_kind``): a latlon grid of
#: 0.15 deg has 2.9 million, 0.125 deg already 4.1 million; each cell costs about 150 bytes
#: when the grid is made, more per shadow.
MAX_GRID_CELLS = 4_000_000

__all__ = [
    "ID_PREFIX_PATTERN", "MAX_CONFIG_BYTES", "MAX_ECHO", "MAX_GRID_CELLS", "MAX_NUMBER_CHARS",
    "MAX_TLE_FILE_BYTES", "MAX_TLE_NAME", "MAX_YAML_DEPTH", "MAX_YAML_NODES",
    "ROS_TIME_MAX_UTC", "ROS_TIME_MIN_UTC",
]
