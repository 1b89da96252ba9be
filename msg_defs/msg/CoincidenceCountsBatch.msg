# Coincidence tables of one link over n consecutive acquisition windows
# (link_emulator.click_batch_windows > 1): the CoincidenceCounts of each window, packed in flat
# primitive arrays. header.stamp: sim time at which the last window was closed.

std_msgs/Header header
string link_id
# Scenario of the link, as in CoincidenceCounts ("single_downlink", ...).
string scenario
# Where the tables come from: "click" (coincidence node) or "count" (link_emulator).
string source

# Per window (n entries each), as in CoincidenceCounts: window bounds, nanoseconds of sim time
# since the Unix epoch ([start, end), end - start = t_acq); window index in the graph's schedule
# (consecutive: window_index[i + 1] = window_index[i] + 1, dimensionless); sequence number
# (consecutive, end a's DetectorClicks sequence for click tables, dimensionless).
int64[] window_start_ns
int64[] window_end_ns
uint64[] window_index
uint64[] sequence

# Number of settings at each end (dimensionless) and their analyser angles, degrees; the CHSH
# and key setting indices (dimensionless), as in CoincidenceCounts: the same for every window.
uint8 n_settings_a
uint8 n_settings_b
float64[] setting_angles_a_deg
float64[] setting_angles_b_deg
uint8[] chsh_a
uint8[] chsh_b
uint8[] key_a
uint8[] key_b
# Coincidences, counts (dimensionless): n * n_settings_a * n_settings_b * 4 entries, window i's
# table at [i * m, (i + 1) * m) with m = n_settings_a * n_settings_b * 4, each in the C order of
# CoincidenceCounts.counts.
uint32[] counts

# Per window: single clicks at each end (counts, after multi-click merging), and the accidental
# coincidences expected (counts): singles_a * singles_b * tau_c / t_acq.
uint64[] singles_a
uint64[] singles_b
float64[] accidentals_expected
# Coincidence window tau_c, seconds.
float64 coincidence_window_s
