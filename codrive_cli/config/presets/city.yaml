# preset: city: the settings that make cooperative taxis work on a city's road network (a real city, an osm: or
# imported map, or a builtin city district). On the Helsinki import with 200 taxis and generated demand the paper's
# defaults completed 7.7 % of requests in 300 s, with 473 off-route recoveries; this preset completes 60.5 % in
# 600 s (44 recoveries, 0 collisions), as scenarios/city/helsinki-200.yaml does. The scenario file and --set
# override any key.
vehicle:
  lateral_grip: 7.0             # tyres' limit [m/s^2]: no steering beyond atan(b grip / v^2) at speed (0.19 rad at
                                # 10 m/s); without it evasive plans pulled up to 37 m/s^2
fleet:
  wait_at: kerb                 # idle taxis and waiting passengers beside the road, clear of traffic
junctions:
  control: keep_clear           # the planner negotiates crossings, but nobody enters a full exit or
                                # meets a car standing inside on its path, or one inside head on
routing:
  avoid_jams: true              # busy vehicles route round queues that have stood 30 s
following:
  mode: leader                  # references brake for the car ahead: queues stay single file
planner:                        # a scenario that names another planner gets none of this section
  name: admm                    # the paper's cooperative planner, whose options these are
  options:
    tracking:
      Q: [1.0, 1.0, 20.0, 2.0]  # tracking weights on [x, y, theta, v]: heading and speed too (the paper: 1, 1, 0,
                                # 0.1; R as the paper's), so cars turn onto kerb hops and curves on time
    collision:
      brake_normal: closest     # braking past a taxi parked at the kerb is no conflict: no swerving past it
    admm:
      iterations: 50            # an inexact inner solve per re-linearisation (default 200): on city-1000 for
                                # 600 s the ADMM took 2.4x less time than at 200, same completion, 0 collisions
      primal_tolerance: 0.01    # ... stopped at 1 cm of row residual and share change (default 1 mm), half the
      dual_tolerance: 0.01      # violation tolerance; and re-linearising at a 1 % cost change (default 0.1 %):
      cost_tolerance: 0.01      # on Helsinki-200 half the ADMM iterations, cost +0.3 %, fewer safety fallbacks
    group_conflicts:
      enabled: true             # cars whose plans conflict are solved together, whatever the rule grouping says
    creep:
      after_s: 4.0              # a car locked by standing ones edges past them at body clearance
    backoff:
      after_s: 10.0             # one whose body blocks a locked car backs off (the only reversing), up to
                                # backoff.distance_m (5 m; the real-city scenarios give 10) per lock, then stands
                                # 6 s so that the other goes first ...
      queue: 5                  # ... with up to 4 cars queued close behind it, where they stand in its way back
                                # (with 3, a knot on city-1000, seed 2, stood from 2,400 s to the end of the hour:
                                # freeing it took 5.25 m back, and with it the 3 cars queued behind)
