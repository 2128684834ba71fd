# Headline pooling sweep (issue 12): 300 vehicles on the builtin city district, two demand levels x every pooled
# dispatcher x seats per vehicle x rebalancing, 2 seeds, 30 simulated minutes each (48 runs; about 90 min with -j 1
# on the 2-core dev machine). The README's pooling table comes from it:
#
#   codrive sweep scenarios/sweeps/pooling-300.yaml -j 1
#   codrive report results/pooling-300                 # report.md: pooling table and plot (against capacity)
#
# - 4,000 trips/h (13 per vehicle-hour): one seat reaches nearly everyone in time, and idle vehicles are there to
#   be placed, so this is where rebalancing shows.
# - 8,000 trips/h (27 per vehicle-hour): more than one-seat vehicles can serve in time (two thirds of the judged
#   requests picked up within max_wait_s with one seat, 99.7 % with four), so this is where seats show.
# Same service limits as pooling.yaml; the same seed gives every run of one demand level the same requests.
name: pooling-300
base: ../city/city-200.yaml
methods:
  - insertion
  - rtv
grid:
  requests.generated.trips_per_hour: [4000, 8000]
  fleet.capacity: [1, 2, 4]
  rebalancing.name: [none, lp]
seeds: 2
distance: road
set:
  fleet.size: 300
  timing.duration_s: 1800.0
  timing.dispatch_period_s: 30.0
  service.max_wait_s: 300.0
  service.max_detour_ratio: 2.0
  service.max_delay_s: 600.0
  rebalancing.period_s: 60.0
  rebalancing.cell_m: 500.0
  planner.name: independent       # pooling is about dispatch: the cooperative planner only adds wall time here
  output.record: false
out: results/pooling-300
