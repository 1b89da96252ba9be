# CHSH Bell test of one link over its last n_runs consecutive windows.
# header.stamp: sim time at the end of the last window included.

std_msgs/Header header
string link_id
string scenario
# "count" or "click" (where the link's tables came from).
string source

# Runs (windows) in the test, and how many of them had no S (an empty setting pair).
uint32 n_runs
uint32 n_undefined_runs
# Window indices and sequence numbers of the first and last run; the runs are consecutive.
uint64 first_window_index
uint64 last_window_index
uint64 first_sequence
uint64 last_sequence
# Start of the first run and length of each run: nanoseconds since the Unix epoch, seconds.
int64 window_start_ns
float64 t_acq_s
# CHSH value per run, in window order (NaN where undefined). Sign convention: S is reported
# so that the ideal singlet with the configured settings gives +2 sqrt 2.
float64[] s_per_run
float64 s_mean
# Sample standard deviation of S over the defined runs.
float64 s_sigma
# Confidence level n: the test passes when s_mean - n_sigma * s_sigma >= 2 and every run is defined.
float64 n_sigma
bool passed

# Quantum bit error rate over key-basis coincidences pooled over the runs, 0..1; NaN where
# there are none (or the link has no key settings). n_key: those coincidences.
float64 qber
uint64 n_key
# Mean coincidence rate over the runs, hertz.
float64 coincidence_rate_hz
# Windows of this link found missing (sequence gaps) since bell_test started; a test never
# spans a gap.
uint64 windows_lost
