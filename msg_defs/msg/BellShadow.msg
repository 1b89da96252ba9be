# A Bell shadow at one instant: the ground cells where the scenario's Bell test passes at n sigma.
# header.stamp: the instant; header.frame_id: "earth".

std_msgs/Header header
# Scenario, e.g. "single_downlink", "double_downlink", "swap", "qber", "qcs_precision".
string scenario
# Satellite id(s) the shadow belongs to (several for a constellation shadow).
string[] satellite_ids
# Reference station for double-downlink and swap shadows ("" if none; "subsatellite" for the
# sub-satellite point), and its position.
string reference_id
float64 reference_latitude_deg
float64 reference_longitude_deg

# Grid: cell centres, degrees (same length). Only cells visible from the satellite are listed.
string grid_kind
float64 grid_step_deg
float64[] latitude_deg
float64[] longitude_deg
# Cell area, square metres (same length).
float64[] cell_area_m2

# Per cell (same length): S mean and sample sigma over the runs (NaN where undefined).
float64[] s_mean
float64[] s_sigma
# Per cell: visible from the satellite(s), and inside the shadow (test passed).
bool[] visible
bool[] in_shadow

# The verdict every cell's test was held to: S_mean - n_sigma * sigma_S >= 2 (standard
# deviations, dimensionless; 1 for the QCS secure shadow), over n_runs runs (windows) of
# t_acq_s seconds each.
float64 n_sigma
uint32 n_runs
float64 t_acq_s
# Totals, square metres.
float64 visibility_area_m2
float64 shadow_area_m2

# --- added by the shadow node (issue: Bell shadows) ---
# Sub-satellite point at the instant, degrees (NaN for a constellation shadow).
float64 subsatellite_latitude_deg
float64 subsatellite_longitude_deg
# Per cell (same length as latitude_deg): pooled QBER over the key-basis coincidences of all
# runs, fraction 0..1 (NaN where undefined: no key settings or no key-basis coincidence).
float64[] qber
# Per cell: runs without an S (strict rule: any makes the cell fail); -1 where the cell was not
# sampled because it provably could not pass (pass probability below skip_below_probability).
int32[] n_undefined_runs
# Per cell, QCS scenarios only (else empty): sync precision t_bin, seconds (inf: no signal).
float64[] t_bin_s
# Shadow area / visibility-shadow area, 0..1 (NaN when nothing is visible).
float64 shadow_fraction
# Passing area fraction of the visible cells in the shadow's outer annulus (angular distance
# from its centroid in 0.8..1.0 of the farthest shadow cell's), 0..1 (NaN if empty).
float64 edge_density
# Accidental model ("physical" or "paper") and swap success probability used (0..1).
string accidental_model
float64 swap_probability

# --- added by the exact pass-probability engine (docs/physics.md §4.1) ---
# Shadow engine: "monte_carlo" (every cell's tables drawn and tested), "tabulated" (every
# cell's verdict drawn from its exact pass probability: s_mean, s_sigma and qber are then NaN,
# n_undefined_runs -1, and coincidences are expected values) or "asymptotic" (the verdict of
# the expected counts, no finite statistics: s_mean = 4 c and s_sigma from the expected
# coincidences, pass_probability 0 or 1).
string engine
# Per cell (same length as latitude_deg; empty when the engine gives none: the Monte Carlo, and
# swap and constellation shadows): probability that the cell's test passes, 0..1.
float64[] pass_probability
# Expected Bell-shadow area (sum of cell area x pass probability) and its standard deviation
# (cells drawn independently), square metres; NaN when pass_probability is empty.
float64 expected_shadow_area_m2
float64 expected_shadow_area_sd_m2
