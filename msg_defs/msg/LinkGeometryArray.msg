# The satellite-station links (and satellite-satellite links when enabled) at one instant, as
# columns: row i of every array below is link i, and every array has the same length.
# By default only the visible links are rows (ephemeris.geometry_rows "visible"): a link of
# these satellites that is not a row is not visible at this instant. With "all", every link.
# header.stamp: sim time; header.frame_id: "earth".
std_msgs/Header header

# The satellites this sample covers (every one propagated, of the topic's shard), whether or
# not a link of theirs is a row. Not a column: its length is the number of satellites.
string[] satellite_ids

# Link id "<end_a>__<end_b>", e.g. "ring_00__nyc".
string[] link_id
# End A (the transmitting end for downlinks: a satellite id) and end B (a station or satellite id).
string[] end_a
string[] end_b

uint8 KIND_SPACE_GROUND = 0
uint8 KIND_SPACE_SPACE = 1
uint8[] kind

# Line-of-sight distance between the ends, metres.
float64[] range_m
# Rate of change of range_m, metres per second (negative while approaching).
float64[] range_rate_mps
# Elevation of end A seen from the ground end B, radians (space-space: 0).
float64[] elevation_rad
# Azimuth of end A seen from the ground end B, clockwise from north, radians in [0, 2 pi).
float64[] azimuth_rad
# True when the link is usable: elevation >= the station's mask (space-ground), or the
# line of sight clears the Earth plus the atmosphere margin (space-space).
bool[] visible
# One-way light time range_m / c, seconds.
float64[] light_time_s

# Transmittance split for the photon sent from A to B, each 0..1:
# diffraction (eta_fs), atmosphere (eta_atm, 1 for space-space), receiving detector (kappa),
# and their product.
float64[] eta_diffraction
float64[] eta_atmosphere
float64[] eta_detector
float64[] eta_total
