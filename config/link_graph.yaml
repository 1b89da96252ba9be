# The live link graph: one satellite of the paper's polar 500 km ring passes over New York City,
# Washington DC and Boston (paper Sec. V A); the graph emulates each visible link, pairs clicks,
# and publishes rolling CHSH Bell tests per link (/links/<id>/bell) and for all (/bell_tests).
#   bellshadow launch config/link_graph.yaml
#   python examples/ground_station_client.py \
#       --id philly --latitude-deg 39.9526 --longitude-deg -75.1652 --duration-s 700
# Every key, its unit and its range: `bellshadow config --defaults` (schema: bellshadow_ros/core/config/schema.py).
seed: 20261212

time:
  start_utc: "2026-06-21T00:01:00Z"
  time_scale: 10.0          # sim seconds per wall second
  duration_s: 800.0         # the pass is over by then
  clock_rate_hz: 50.0

constellation:
  synthetic:
    - kind: polar_ring
      n_satellites: 1
      altitude_m: 500000.0
      inclination_deg: 90.0
      raan_deg: 197.0
      phase_deg: 12.2
      epoch_utc: "2026-06-21T00:00:00Z"   # overhead NYC about 480 s after this

hardware:                   # paper Table I
  source_rate_hz: 1.0e7
  sat_detector_efficiency: 0.5
  sat_dark_count_rate_hz: 100.0
  eta_zenith: 0.5
  air_mass: secz

station_defaults:
  background_rate_hz: 10000.0
  dark_count_rate_hz: 100.0
  setting_angles_deg: [0.0, 45.0, -22.5, 22.5]   # CHSH b1, b2 and key settings 0, 45

ground_stations_file: us_east_stations.yaml

ephemeris:
  rate_hz: 1.0              # link geometry samples per sim second (windows interpolate)

bell:
  t_acq_s: 1.0e-3           # one run = one acquisition window
  n_runs: 30                # runs per test
  n_sigma: 1.0              # verdict: S_mean - n_sigma * sigma_S >= 2, no undefined run
  coincidence_window_s: 1.0e-9
  accidental_model: physical
  key_settings: true        # QBER over the {0, 45} deg key basis
  publish_stride_runs: 0    # 0: one test per n_runs windows

link_emulator:
  satellite_ids: []         # this emulator's share; several emulators can split a constellation
  scenario: single_downlink # for every satellite-station link, except:
  uplink_stations: []       # stations whose single links are uplinks (source on the ground)
  click_links: [ring_00__nyc]            # click level (time tags); the rest count level
  double_downlink_pairs: ["nyc:boston"]  # link ring_00__nyc__boston, both photons downlinked
  swap_pairs: ["nyc:washington_dc"]      # two downlinks + entanglement swap at the satellite
  swap_probability: 0.9
  test_period_s: 10.0       # a Bell test (n_runs windows) every 10 sim s per link; 0: continuous

recorder:
  rrd_path: out/link_graph.rrd

launch:
  nodes: [ephemeris, link_emulator, coincidence, bell_test, shadow, rerun_recorder]
