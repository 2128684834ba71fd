# Mixed traffic: the share of cooperative (CAV) background vehicles on city-200-mixed (200 taxis and 1,000
# background vehicles per hour on builtin:city, 30 minutes): 0 (all human-driven, IDM) to 1 (all planned with the
# taxis by the ADMM). What the penetration rate does to the taxi service, to the background's travel times and to
# the network's throughput.
#
#   codrive sweep scenarios/sweeps/mixed.yaml -j 2
#   codrive report results/mixed              # report.md gets the traffic table and plots/traffic_penetration.png
name: mixed
base: ../city/city-200-mixed.yaml
methods:
  - distance_first
grid:
  traffic.cav_share: [0.0, 0.25, 0.5, 0.75, 1.0]
seeds: [0, 1]
set:
  output.record: false
out: results/mixed
