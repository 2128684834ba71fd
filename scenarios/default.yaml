# yaml-language-server: $schema=../docs/reference/scenario.schema.json
# The default scenario: runs offline on the embedded default town, no API key needed.
#   codrive run scenarios/default.yaml
name: default
map: builtin:default
seed: 0
fleet:
  size: 10
requests:
  model: paper          # (fleet + 1) requests at t = 0, then randint(0, 3) every request_period_s
  total: 30
timing:
  dt: 0.1
  horizon_s: 2.0
  replan_s: 2.0
  request_period_s: 10.0
  duration_s: 200.0
  max_wait_s: 40.0
dispatcher:
  name: distance_first
planner:
  name: admm            # cooperative: rule subgraphs + dual consensus ADMM; `independent` is the uncoordinated baseline
  grouping: rule
output:
  dir: results
  record: true
