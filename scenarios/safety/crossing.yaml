# yaml-language-server: $schema=../../docs/reference/scenario.schema.json
# Crossing at a signal-free junction: eastbound and northbound vehicles reach the conflict point together.
name: safety-crossing
map: builtin:default
seed: 0
fleet:
  size: 2
  scripted:
    - {path: [[-60, -1.75], [60, -1.75]], start_speed: 10.0}
    - {path: [[1.75, -60], [1.75, 60]], start_speed: 10.0}
requests: {model: none}
timing: {duration_s: 16}
planner: {name: admm, grouping: rule, options: {}}
output: {record: false}
