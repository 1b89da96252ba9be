# Default scenario: the paper's double-downlink QKD setting. One satellite in a polar 500 km
# circular orbit passes over New York City, Boston and Washington DC (paper Sec. V A).
# Every key, its unit and its range: bellshadow_ros/core/config.py (SCHEMA); `bellshadow config
# --defaults` prints them all.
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

launch:
  nodes: [ephemeris]
