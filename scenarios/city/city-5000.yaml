# yaml-language-server: $schema=../../docs/reference/scenario.schema.json
# 5,000 cooperative taxis on a 24 x 24 city district (662 lane-km, multi-lane arterials), the largest builtin
# district, with city-1000's demand per vehicle: 6 trips per vehicle-hour, 30,000 trips/h, the same trip lengths
# and hotspots. The target beyond 1,000: 0 collisions and peak RSS under 4 GB over 10 simulated minutes.
name: city-5000
map: builtin:city-24          # 24 x 24 junctions, 4.6 km square, 662 lane-km, 35,000 kerb places at 9.4 m
seed: 0
preset: city                    # grip, kerb stops, keep-clear junctions, leader following, jam-aware
                                # routing, the planner's city options (codrive_cli/config/presets/city.yaml)
fleet:
  size: 5000
requests:
  model: generated
  generated:
    trips_per_hour: 30000       # flat profile: ~8.3 trips/s, 6 per vehicle-hour as city-1000
    profile: flat
    cell_m: 250.0
    trip_length_m: 2500.0       # as city-1000: trips of city length, fewer cut by the larger district's edges
    trip_length_sigma: 0.5
    min_trip_m: 300.0
    hotspots: 6
    hotspot_share: 0.5
timing:
  duration_s: 3600.0
  max_wait_s: 300.0
dispatcher:
  name: distance_first
  radius_m: 1500.0              # candidate vehicles within 1.5 km of a request ...
  max_candidates: 20            # ... the 20 nearest: dispatch stays linear in the fleet
planner:
  options:
    backoff:
      distance_m: 10.0          # a car blocking a locked one backs off up to 10 m per lock (default 5)
output:
  dir: results
  record: true
  recording:
    period_s: 1.0               # every vehicle once a second in the .rrd ...
    full_rate_vehicles: 20      # ... and the first 20 at every step
    bev_every: 10
    plans: full_rate            # predicted trajectories of those 20 only
  trajectories:
    period_s: 1.0
    full_rate_vehicles: 20
