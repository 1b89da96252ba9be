# Satellites from a TLE file (config/sample.tle) over the paper's three US East Coast
# stations: the whole graph for 600 sim s at 10x, recorded to out/tle_sample.rrd.
time:
  start_utc: "2018-05-15T15:00:00Z"
  time_scale: 10.0
  duration_s: 600.0
constellation:
  tle_files: [sample.tle]
ground_stations_file: us_east_stations.yaml
recorder:
  rrd_path: out/tle_sample.rrd
launch:
  nodes: [ephemeris, link_emulator, bell_test, shadow, rerun_recorder]
