# Time-tagged detector clicks of one end of one link over n consecutive acquisition windows
# (link_emulator.click_batch_windows > 1): the DetectorClicks of each window, packed in flat
# primitive arrays. Window i's clicks are time_tags_ps[click_offsets[i]:click_offsets[i + 1]]
# (and the same slices of setting_index and outcome).
# header.stamp: sim time at which the last window was closed; header.frame_id: the end's id.

std_msgs/Header header
string link_id
# Which end: "a" or "b".
string end

# Per window (n entries each), as in DetectorClicks: window bounds, nanoseconds of sim time
# since the Unix epoch ([start, end), end - start = t_acq); window index in the graph's schedule
# (consecutive: window_index[i + 1] = window_index[i] + 1, dimensionless); sequence number
# (consecutive, one per window per (link, end), dimensionless).
int64[] window_start_ns
int64[] window_end_ns
uint64[] window_index
uint64[] sequence
# Per window: one-way light time from the source to this end at window_start_ns, seconds, and
# its rate of change (dimensionless, range rate / c).
float64[] light_time_s
float64[] light_time_rate

# This end's analyser angles, degrees (the same for every window); setting_index points into it.
float64[] setting_angles_deg

# CSR offsets into the click arrays, clicks (dimensionless): n + 1 entries, click_offsets[0] = 0,
# non-decreasing, click_offsets[n] = len(time_tags_ps).
uint32[] click_offsets
# Click time tags, picoseconds of detection time since their window's window_start_ns, sorted
# ascending within each window, each >= 0.
int64[] time_tags_ps
# Index into setting_angles_deg for each click (dimensionless, same length as time_tags_ps).
uint8[] setting_index
# Measurement outcome of each click, +1 or -1 (dimensionless, same length as time_tags_ps).
int8[] outcome
