"""What every bellshadow node shares, in one home: QoS profiles (:mod:`.qos`), topic and service
names (:mod:`.names`), parameter descriptors and config loading (:mod:`.params`), diagnostics
(:mod:`.diagnostics`), start-up and spin (:mod:`.run`), message conversions and checks
(:mod:`.convert`, :mod:`.windows`, :mod:`.shadows`), the link plan's wiring (:mod:`.planner`)
and who may publish each input stream (:mod:`.sources`).

The QoS profiles and names are re-exported here (``common.RELIABLE``, ``common.TOPIC_EPHEMERIS``).
"""

from .names import *  # noqa: F401,F403
from .qos import *  # noqa: F401,F403
