# yaml-language-server: $schema=../../docs/reference/scenario.schema.json
# 200 cooperative taxis for one hour on the builtin city district (104 lane-km, multi-lane arterials), with
# generated demand that keeps most of the fleet busy (a mean of 124 over 600-3,600 s on seeds 0 and 1, CR 93 %).
# Target: >= 5x real time on 2 cores, 0 collisions, flat memory (benchmarks/bench_city.py).
name: city-200
map: builtin:city
seed: 0
preset: city                    # grip, kerb stops, keep-clear junctions, leader following, jam-aware
                                # routing, the planner's city options (codrive_cli/config/presets/city.yaml)
fleet:
  size: 200
requests:
  model: generated
  generated:
    trips_per_hour: 1800        # flat profile: ~0.5 trips/s, 110-150 of the 200 busy, none saturated
    profile: flat
    cell_m: 250.0
    trip_length_m: 1500.0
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
