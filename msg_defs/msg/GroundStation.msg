# One optical ground station (a receiving telescope with its detectors).

# Station id, unique in the graph (e.g. "nyc").
string id
# WGS84 geodetic latitude, degrees north (-90..90).
float64 latitude_deg
# WGS84 longitude, degrees east (-180..180).
float64 longitude_deg
# Height above the WGS84 ellipsoid, metres.
float64 height_m

# Telescope aperture radius, metres (paper: 0.60).
float64 telescope_radius_m
# Detector efficiency, 0..1 (paper kappa_gs: 0.5).
float64 detector_efficiency
# Background click rate at the telescope, hertz (paper: 1e3..1e5).
float64 background_rate_hz
# Dark-count rate of the detectors, hertz (paper: 1e2..1e4).
float64 dark_count_rate_hz
# Elevation mask: links below it are not visible, degrees (paper: 0).
float64 elevation_mask_deg

# Analyser angles this station picks from, degrees, and the probability of each (sum 1).
float64[] setting_angles_deg
float64[] setting_probabilities

# True when this station's clicks come from real hardware (published by the station itself)
# rather than being emulated by the graph.
bool hardware_in_the_loop
# For hardware_in_the_loop stations: the fully qualified name of the node that publishes the
# station's clicks (e.g. "/nyc_time_tagger"); clicks of the station from any other node are
# refused. Empty for emulated stations.
string source_node
