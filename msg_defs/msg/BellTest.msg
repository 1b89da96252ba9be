# Rolling CHSH Bell test of one link over its last n_runs windows.
# header.stamp: sim time of the last window included.

std_msgs/Header header
string link_id
string scenario

# Runs (windows) in the test, and how many of them had no S (an empty setting pair).
uint32 n_runs
uint32 n_undefined_runs
# CHSH value per run, in window order (NaN where undefined). Sign convention: S is reported
# so that the ideal singlet with the configured settings gives +2 sqrt 2.
float64[] s_per_run
float64 s_mean
# Sample standard deviation of S over the defined runs.
float64 s_sigma
# Confidence level n: the test passes when s_mean - n_sigma * s_sigma >= 2 and every run is defined.
float64 n_sigma
bool passed

# Quantum bit error rate over key-basis coincidences, 0..1; NaN where there are none.
float64 qber
# Mean coincidence rate over the runs, hertz.
float64 coincidence_rate_hz
