# A 100-satellite Walker delta constellation (53 deg: 100/10/1 at 550 km) with space links.
time:
  start_utc: "2026-06-21T00:00:00Z"
constellation:
  synthetic:
    - {kind: walker_delta, total: 100, planes: 10, phasing: 1, altitude_m: 550000.0,
       inclination_deg: 53.0}
links:
  space_links: true
ground_stations_file: us_east_stations.yaml
