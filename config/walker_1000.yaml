# A 1000-satellite Walker delta shell (53 deg: 1000/40/1 at 550 km) over 100 ground stations
# around the world (config/world_100_stations.yaml: observatories and cities), count mode:
# Bell tests (30 windows of 1 ms every 10 sim s) on every visible satellite-station link, the
# batched data plane (one topic per shard, not per link: 100 000 links), every satellite's
# single-downlink shadow at 1 deg with the tabulated engine every 60 sim s, recorded to
# out/walker_1000.rrd. As two shards on two hosts:
#   host A: bellshadow launch config/walker_1000.yaml --shard 1/2
#   host B: bellshadow launch config/walker_1000.yaml --shard 2/2 --nodes link_emulator,bell_test,shadow
time:
  start_utc: "2026-06-21T00:00:00Z"
  time_scale: 1.0
  duration_s: 600.0
constellation:
  synthetic:
    - {kind: walker_delta, total: 1000, planes: 40, phasing: 1, altitude_m: 550000.0,
       inclination_deg: 53.0}
links:
  space_links: false
ground_stations_file: world_100_stations.yaml
bell:
  t_acq_s: 0.001
  n_runs: 30
link_emulator:
  test_period_s: 10.0
  data_plane: batched
shadow:
  grid_step_deg: 1.0
  period_s: 60.0
  scenarios: [single_downlink]
  engine: tabulated
recorder:
  rrd_path: out/walker_1000.rrd
launch:
  nodes: [ephemeris, link_emulator, bell_test, shadow, rerun_recorder]
