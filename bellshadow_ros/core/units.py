"""Physical constants and unit factors of the core, each defined once (SI)."""

#: Speed of light in vacuum, metres per second.
SPEED_OF_LIGHT_M_S = 299792458.0
#: Nanoseconds per second (sim time is integer nanoseconds since the Unix epoch).
NS_PER_S = 1_000_000_000
#: Picoseconds per second (click time tags are integer picoseconds).
PS_PER_S = 1_000_000_000_000
