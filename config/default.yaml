# Default scenario (`make run`): the paper's double-downlink QKD setting. One satellite in a
# polar 500 km circular orbit passes over New York City, Boston and Washington DC (paper
# Sec. V A). The whole graph runs for one pass (900 sim s at 10x: about 90 s of wall time):
# ephemeris -> link_emulator (count level) -> bell_test, the shadow node, and the Rerun
# recorder, which saves out/bellshadow.rrd and serves a web viewer on 127.0.0.1; the markers
# node republishes the graph for RViz and Foxglove.
# Every key, its unit and its range: bellshadow_ros/core/config/schema.py; `bellshadow config
# --defaults` prints them all. Editors check this file against bellshadow.schema.json (the line
# below; `bellshadow config --json-schema` prints it).
# yaml-language-server: $schema=bellshadow.schema.json
seed: 20261212

time:
  # With the ring's raan_deg and phase_deg below, the satellite passes overhead New York
  # City 450 s after start (the pass is visible from NYC for about 10 minutes around that).
  start_utc: "2026-06-21T00:00:00Z"
  time_scale: 10.0        # sim seconds per wall second
  duration_s: 900.0       # sim seconds, then the graph stops
  clock_rate_hz: 50.0

constellation:
  synthetic:
    - kind: polar_ring
      n_satellites: 1
      altitude_m: 500000.0
      inclination_deg: 90.0
      raan_deg: 197.0
      phase_deg: 12.2

hardware:                 # paper Table I
  wavelength_m: 810.0e-9
  sat_telescope_radius_m: 0.10
  sat_detector_efficiency: 0.5
  sat_dark_count_rate_hz: 100.0
  source_rate_hz: 1.0e7
  eta_zenith: 0.5
  air_mass: secz

station_defaults:
  telescope_radius_m: 0.60
  detector_efficiency: 0.5
  background_rate_hz: 10000.0
  dark_count_rate_hz: 100.0
  elevation_mask_deg: 0.0
  setting_angles_deg: [0.0, 45.0, -22.5, 22.5]

ground_stations_file: us_east_stations.yaml

ephemeris:
  rate_hz: 1.0

bell:
  t_acq_s: 10.0e-3          # one run = one 10 ms acquisition window (memory coherence time)
  n_runs: 30                # runs per Bell test
  n_sigma: 1.0              # verdict: S_mean - 1 sigma_S >= 2, no undefined run
  coincidence_window_s: 1.0e-9
  accidental_model: physical
  key_settings: true        # QKD: key settings {0, 45} deg at both ends; QBER per test

link_emulator:
  scenario: single_downlink                 # satellite-station links: one photon kept on board
  double_downlink_pairs: ["nyc:boston", "nyc:washington_dc"]   # the QKD city pairs
  click_links: []                           # all count level (click level: see link_graph.yaml)
  test_period_s: 10.0                       # a Bell test every 10 sim s per link

shadow:
  grid_step_deg: 1.0
  period_s: 10.0            # a shadow snapshot every 10 sim s
  scenarios: [double_downlink, single_downlink]
  reference_station: nyc    # double-downlink shadow: the points that pass a test with NYC

recorder:
  mode: auto                # no display: save out/bellshadow.rrd and serve on 127.0.0.1
  rrd_path: out/bellshadow.rrd

launch:
  # markers: the graph in standard types (visualization_msgs, sensor_msgs) for RViz and
  # Foxglove (config/foxglove_layout.json)
  nodes: [ephemeris, link_emulator, bell_test, shadow, rerun_recorder, markers]
