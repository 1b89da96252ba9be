# The satellites passing over one ground station (stations/<id>/passes, transient local, the
# latest kept for late readers): published by the ephemeris at the first geometry sample and
# whenever a satellite rises above the station's elevation mask or sets, from the geometry it
# publishes on links/geometry (a pass is seen at the samples, one a sim second by default).
# header.stamp: sim time of that sample; header.frame_id: "earth".

std_msgs/Header header
string station_id

# The passes under way (n entries, by rise time): the satellite; the sim time it rose, ns since
# the Unix epoch (the first sample it was visible in: the run's first sample for a pass under
# way then); its elevation at this sample and the largest so far, radians.
string[] satellite_ids
int64[] rise_ns
float64[] elevation_rad
float64[] max_elevation_rad

# The passes that ended at this sample (m entries): the satellite, its rise and set sim times
# (set: the first sample it was not visible in), ns, and its largest elevation, radians.
string[] ended_satellite_ids
int64[] ended_rise_ns
int64[] ended_set_ns
float64[] ended_max_elevation_rad
