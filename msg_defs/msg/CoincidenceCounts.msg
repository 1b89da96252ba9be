# Coincidence table of one link over one acquisition window (one Bell-test run).
# header.stamp: sim time at which the window was closed.

std_msgs/Header header
string link_id
# Scenario of the link, e.g. "single_downlink", "double_downlink".
string scenario

# Run window, nanoseconds of sim time since the Unix epoch: [start, end).
int64 window_start_ns
int64 window_end_ns
# Increments by one per window per link; a gap means a lost window.
uint64 sequence

# Number of settings at each end; counts has n_settings_a * n_settings_b * 4 entries, in
# C order over [setting_a, setting_b, outcome_a (0: +1, 1: -1), outcome_b (0: +1, 1: -1)].
uint8 n_settings_a
uint8 n_settings_b
float64[] setting_angles_a_deg
float64[] setting_angles_b_deg
uint32[] counts

# Single clicks at each end over the window.
uint64 singles_a
uint64 singles_b
# Expected accidental coincidences over the window (from singles and the coincidence window).
float64 accidentals_expected
# Coincidence window tau_c, seconds.
float64 coincidence_window_s
