# Ride-pooling and idle rebalancing (issue 12) on the builtin city district: pooled dispatchers x seats per
# vehicle x rebalancing x fleet size x seeds, 300 vehicles being the headline size.
#
#   codrive sweep scenarios/sweeps/pooling.yaml -j 2          # 2 methods x 3 capacities x 2 rebalancing x 2 sizes x 3 seeds
#   codrive report results/pooling                            # report.md gets the pooling table and plot
#
# Both pooled dispatchers batch requests every 30 s (timing.dispatch_period_s) and respect the service limits
# (service.max_wait_s, detour ratio and delay) for everyone on board. Capacity 1 is the paper's one-rider service.
name: pooling
base: ../city/city-200.yaml
methods:
  - insertion
  - rtv
grid:
  fleet.capacity: [1, 2, 4]
  rebalancing.name: [none, lp]
  fleet.size: [150, 300]
seeds: 3
distance: road
set:
  timing.dispatch_period_s: 30.0
  service.max_wait_s: 300.0
  service.max_detour_ratio: 2.0
  service.max_delay_s: 600.0
  rebalancing.period_s: 60.0
  rebalancing.cell_m: 500.0
  planner.name: independent       # pooling is about dispatch: the cooperative planner only adds wall time here
  output.record: false
out: results/pooling
