"""rclpy nodes: thin adapters that declare parameters, wire topics and call the core."""

from ..core.procs import quiet_start as _quiet_start

# A node started by `bellshadow launch` (stop signals held): a stop while it still imports
# (rclpy, numpy, ...) ends it quietly; nodes/common/run.py sets the handlers of the spin.
_quiet_start()
