# One satellite's state at header.stamp (in the parent Ephemeris).

# Satellite id, unique in the graph (e.g. "ring_03", or the TLE name).
string id
# NORAD catalogue number from the element set (0 for synthetic orbits).
uint32 norad_id

# Where the orbit came from.
uint8 SOURCE_TLE = 0
uint8 SOURCE_SYNTHETIC = 1
uint8 source
# Human-readable origin: TLE file name, or the synthetic pattern (e.g. "polar_ring 10 @ 500 km").
string source_detail

# Position in the Earth-fixed frame "earth" (ECEF, ITRS), metres.
float64[3] position_ecef_m
# Velocity in the Earth-fixed frame "earth" (ECEF, ITRS), metres per second.
float64[3] velocity_ecef_mps

# WGS84 geodetic latitude of the sub-satellite point, degrees north (-90..90).
float64 latitude_deg
# WGS84 longitude of the sub-satellite point, degrees east (-180..180).
float64 longitude_deg
# Height above the WGS84 ellipsoid, metres.
float64 altitude_m
