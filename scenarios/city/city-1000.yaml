# 1,000 cooperative taxis for one hour on a 13 x 13 city district (182 lane-km, multi-lane arterials), with
# generated demand that keeps most of the fleet busy and steady: 6,000 trips/h, a mean of 511-551 busy over
# 600-3,600 s on seeds 0-3 (492-624 at the end, CR 90-92 %), and both seeds tried keep up at 6,500 too (README);
# busy vehicles route round jams, and locked cars back off with the queue behind them.
# The city-scale target: >= 1x real time on 2 cores, 0 collisions, flat memory (benchmarks/bench_city.py).
name: city-1000
map: builtin:city-13          # 13 x 13 junctions, 2.4 km square, 182 lane-km: room for trips of city length
seed: 0
vehicle:
  lateral_grip: 7.0             # tyres' limit [m/s^2]: no steering beyond atan(b grip / v^2) at speed (0.19 rad at
                                # 10 m/s); without it evasive plans pulled up to 37 m/s^2 (README)
fleet:
  size: 1000
  wait_at: kerb                 # idle taxis and waiting passengers beside the road, clear of traffic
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
      after_s: 10.0               # one whose body blocks a locked car backs off (the only reversing) ...
      distance_m: 10.0            # ... up to 10 m per lock, then stands 6 s so that the other goes first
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
