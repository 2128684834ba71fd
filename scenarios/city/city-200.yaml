# 200 cooperative taxis for one hour on the builtin city district (104 lane-km, multi-lane arterials), with
# generated demand that keeps most of the fleet busy (a mean of 124 over 600-3,600 s on seeds 0 and 1, CR 93 %).
# Target: >= 5x real time on 2 cores, 0 collisions, flat memory (benchmarks/bench_city.py).
name: city-200
map: builtin:city
seed: 0
vehicle:
  lateral_grip: 7.0             # tyres' limit [m/s^2]: no steering beyond atan(b grip / v^2) at speed (0.19 rad at
                                # 10 m/s); without it evasive plans pulled up to 37 m/s^2 (README)
fleet:
  size: 200
  wait_at: kerb                 # idle taxis and waiting passengers beside the road, clear of traffic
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
junctions:
  control: keep_clear           # the planner negotiates crossings, but nobody enters a full exit or
                                # meets a car standing inside on its path, or one inside head on
routing:
  avoid_jams: true              # busy vehicles route round queues that have stood 30 s (README)
following:
  mode: leader                  # references brake for the car ahead: queues stay single file
planner:
  name: admm
  options:
    tracking:
      Q: [1.0, 1.0, 20.0, 2.0]    # tracking weights on [x, y, theta, v]: heading and speed too (the paper: 1, 1, 0,
                                  # 0.1; R as the paper's), so cars turn onto kerb hops and curves on time (README)
    collision:
      brake_normal: closest       # braking past a taxi parked at the kerb is no conflict: no swerving past it
    group_conflicts:
      enabled: true               # cars whose plans conflict are solved together, whatever the rule grouping says
    creep:
      after_s: 4.0                # a car locked by standing ones edges past them at body clearance
    backoff:
      after_s: 10.0               # one whose body blocks a locked car backs off up to 5 m (the only reversing)
      queue: 3                    # ... with up to 2 cars queued close behind it, where they stand in its way back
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
