# Time-tagged detector clicks of one end of one link over one window, as a time tagger emits them.
# header.stamp: sim time at which the window was closed; header.frame_id: the end's id
# (satellite or station id).

std_msgs/Header header
string link_id
# Which end: "a" or "b".
string end

# Acquisition window: pairs emitted in [window_start_ns, window_end_ns) of sim time,
# nanoseconds since the Unix epoch. window_index k: window_start_ns = epoch + k * t_acq
# (the graph's schedule); both ends of a window carry the same index.
int64 window_start_ns
int64 window_end_ns
uint64 window_index
# Increments by one per published window per (link, end); a gap means a lost window.
uint64 sequence

# One-way light time from the source to this end at window_start_ns, seconds (0 for an end
# measuring at the source), and its rate of change (dimensionless, range rate / c): the
# coincidence node removes t_light = light_time_s + light_time_rate * t_emit before pairing.
float64 light_time_s
float64 light_time_rate

# This end's analyser angles, degrees; setting_index points into this list.
float64[] setting_angles_deg

# Click time tags, picoseconds of detection time since window_start_ns, sorted ascending,
# each >= 0 (a photon emitted near the window's end may be detected after window_end_ns).
int64[] time_tags_ps
# Index into setting_angles_deg for each click (same length as time_tags_ps).
uint8[] setting_index
# Measurement outcome of each click, +1 or -1 (same length as time_tags_ps).
int8[] outcome
