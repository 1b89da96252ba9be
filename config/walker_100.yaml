# A 100-satellite Walker delta constellation (53 deg: 100/10/1 at 550 km) with space links,
# over the paper's three US East Coast stations: the whole graph for 600 sim s at 10x, Bell
# tests on every visible satellite-station link, every satellite's single-downlink shadow
# every 30 sim s with the tabulated engine, recorded to out/walker_100.rrd.
time:
  start_utc: "2026-06-21T00:00:00Z"
  time_scale: 10.0
  duration_s: 600.0
constellation:
  synthetic:
    - {kind: walker_delta, total: 100, planes: 10, phasing: 1, altitude_m: 550000.0,
       inclination_deg: 53.0}
links:
  space_links: true
ground_stations_file: us_east_stations.yaml
shadow:
  grid_step_deg: 1.0
  period_s: 30.0
  scenarios: [single_downlink]
  engine: tabulated          # 100 shadows a snapshot: each cell's exact pass probability
recorder:
  rrd_path: out/walker_100.rrd
launch:
  nodes: [ephemeris, link_emulator, bell_test, shadow, rerun_recorder]
