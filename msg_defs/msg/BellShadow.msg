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

float64 n_sigma
uint32 n_runs
float64 t_acq_s
# Totals, square metres.
float64 visibility_area_m2
float64 shadow_area_m2
