# yaml-language-server: $schema=../../docs/reference/scenario.schema.json
# 1,000 cooperative taxis for one hour on a 13 x 13 city district (182 lane-km, multi-lane arterials), with
# generated demand that keeps most of the fleet busy and steady: 6,000 trips/h, a mean of 511-551 busy over
# 600-3,600 s on seeds 0-3 (492-624 at the end, CR 90-92 %), and both seeds tried keep up at 6,500 too (README);
# busy vehicles route round jams, and locked cars back off with the queue behind them.
# The city-scale target: >= 1x real time on 2 cores, 0 collisions, flat memory (benchmarks/bench_city.py).
name: city-1000
map: builtin:city-13          # 13 x 13 junctions, 2.4 km square, 182 lane-km: room for trips of city length
seed: 0
preset: city                    # grip, kerb stops, keep-clear junctions, leader following, jam-aware
                                # routing, the planner's city options (codrive_cli/config/presets/city.yaml)
fleet:
  size: 1000
requests:
  model: generated
  generated:
    trips_per_hour: 6000        # flat profile: ~1.7 trips/s, most of the fleet busy (README)
    profile: flat
    cell_m: 250.0
    trip_length_m: 2500.0       # drawn median about 1.4 km on this map (the district's edges cut the long ones)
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
