# Coincidence table of one link over one acquisition window (one Bell-test run).
# header.stamp: sim time at which the window was closed (window_end_ns).

std_msgs/Header header
string link_id
# Scenario of the link: "single_downlink", "single_uplink", "double_downlink", "swap".
string scenario
# Where the table comes from: "count" (drawn at count level by link_emulator) or "click"
# (coincidence node, from two click streams, emulated or from hardware).
string source

# Run window, nanoseconds of sim time since the Unix epoch: [start, end).
int64 window_start_ns
int64 window_end_ns
# Window index in the graph's schedule (window_start_ns = epoch + index * t_acq).
uint64 window_index
# Increments by one per window per link; a gap means a lost window. For click-level tables it is
# the sequence number of end a's DetectorClicks of the same window.
uint64 sequence

# Number of settings at each end; counts has n_settings_a * n_settings_b * 4 entries, in
# C order over [setting_a, setting_b, outcome_a (0: +1, 1: -1), outcome_b (0: +1, 1: -1)].
uint8 n_settings_a
uint8 n_settings_b
float64[] setting_angles_a_deg
float64[] setting_angles_b_deg
# Indices (into the angle lists) of the CHSH settings (a1, a2) and (b1, b2), and of the key
# (QKD) settings at each end (empty: no key basis).
uint8[] chsh_a
uint8[] chsh_b
uint8[] key_a
uint8[] key_b
uint32[] counts

# Single clicks at each end over the window (click level: after multi-click merging).
uint64 singles_a
uint64 singles_b
# Expected accidental coincidences over the window: singles_a * singles_b * tau_c / t_acq.
float64 accidentals_expected
# Coincidence window tau_c, seconds.
float64 coincidence_window_s
