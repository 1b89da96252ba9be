# The paper's QKD network (its Sec. V A): New York City, Washington DC, Boston.
ground_stations:
  - {id: nyc, latitude_deg: 40.7128, longitude_deg: -74.0060}
  - {id: washington_dc, latitude_deg: 38.9072, longitude_deg: -77.0369}
  - {id: boston, latitude_deg: 42.3601, longitude_deg: -71.0589}
