# yaml-language-server: $schema=../../docs/reference/scenario.schema.json
# Paper setting 15 vehicles x 30 requests (CoDriveVLM Table II). The paper used CARLA's Town10HD:
#   codrive run scenarios/paper/15x30.yaml --set map=Town10HD.xodr   (CARLA's OpenDRIVE file)
name: paper-15x30
map: builtin:default
seed: 0
fleet:
  size: 15
requests:
  model: paper
  total: 30
  per_period: [0, 3]
  origin_distance: [15.0, 500.0]
  destination_distance: [10.0, 30.0]
timing: {dt: 0.1, horizon_s: 2.0, replan_s: 2.0, request_period_s: 10.0, duration_s: 200.0, max_wait_s: 40.0}
vehicle: {wheelbase: 2.8, length: 4.7, width: 1.8, steer_max: 0.6, accel_min: -5.0, accel_max: 3.0, v_ref: 10.0}
dispatcher:
  name: distance_first
planner:
  name: admm            # cooperative: rule subgraphs + dual consensus ADMM; `independent` is the uncoordinated baseline
  grouping: rule
output:
  dir: results
