# Whole-Earth Bell shadows of the paper's 10-satellite polar ring (Sec. V, Fig. 9):
#   bellshadow launch config/shadows.yaml
# The shadow node publishes every satellite's shadow for each scenario below on
# /shadows/<scenario> every shadow.period_s sim seconds, and serves /shadows/compute.
seed: 20261212

time:
  start_utc: "2026-06-21T00:00:00Z"
  time_scale: 5.0          # sim s per wall s; a 1 deg snapshot of 10 shadows takes ~0.3-0.5 s
  duration_s: 600.0
  clock_rate_hz: 20.0

constellation:
  synthetic:
    - kind: polar_ring
      n_satellites: 10
      altitude_m: 500000.0
      inclination_deg: 90.0

hardware:                  # paper Table I
  sat_telescope_radius_m: 0.10
  sat_detector_efficiency: 0.5
  sat_dark_count_rate_hz: 100.0
  source_rate_hz: 1.0e7
  eta_zenith: 0.5
  air_mass: secz           # or kasten_young (bounded)

links:
  space_links: true        # the constellation shadow joins satellites over visible links
  atmosphere_margin_m: 100000.0

station_defaults:          # every grid cell is a station with these parameters
  telescope_radius_m: 0.60
  detector_efficiency: 0.5
  background_rate_hz: 1000.0
  dark_count_rate_hz: 100.0
  elevation_mask_deg: 0.0

ground_stations_file: us_east_stations.yaml   # nyc, washington_dc, boston

bell:
  t_acq_s: 1.0e-3          # one run; the test is n_runs consecutive runs
  n_runs: 30
  n_sigma: 1.0
  accidental_model: paper  # the paper's noise trends (contract §3); or physical
  key_settings: false      # CHSH settings only (the paper's Bell shadows)

shadow:
  grid_step_deg: 1.0       # 0.25 works too (a few seconds per snapshot of 10 shadows)
  grid_kind: latlon        # or equal_area
  period_s: 10.0           # sim seconds between snapshots
  scenarios: [single_downlink, double_downlink, qber]
  reference_station: nyc   # or subsatellite
  swap_probability: 0.9
  qber_max: 0.11
  qcs_n_min: 30.0
  qcs_target_s: 1.0e-9
  workers: 2               # processes per snapshot (same shadows for any number)

recorder:
  rrd_path: out/shadows.rrd

launch:
  nodes: [ephemeris, link_emulator, bell_test, shadow, rerun_recorder]
