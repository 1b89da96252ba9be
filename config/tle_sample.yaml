# Real element sets (config/sample.tle, epoch 2018-05-15) propagated near their epoch.
time:
  start_utc: "2018-05-15T15:00:00Z"
  time_scale: 10.0
constellation:
  tle_files: [sample.tle]
ground_stations_file: us_east_stations.yaml
