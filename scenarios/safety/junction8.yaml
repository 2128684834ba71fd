# yaml-language-server: $schema=../../docs/reference/scenario.schema.json
# 4-way signal-free junction with 8 vehicles: two per approach on the right-hand lane, all straight through,
# the leaders reaching the centre at the same moment.
name: safety-junction8
map: builtin:default
seed: 0
fleet:
  size: 8
  scripted:
    - {path: [[-40, -1.75], [50, -1.75]], start_speed: 10.0}
    - {path: [[-52, -1.75], [38, -1.75]], start_speed: 10.0}
    - {path: [[1.75, -40], [1.75, 50]], start_speed: 10.0}
    - {path: [[1.75, -52], [1.75, 38]], start_speed: 10.0}
    - {path: [[40, 1.75], [-50, 1.75]], start_speed: 10.0}
    - {path: [[52, 1.75], [-38, 1.75]], start_speed: 10.0}
    - {path: [[-1.75, 40], [-1.75, -50]], start_speed: 10.0}
    - {path: [[-1.75, 52], [-1.75, -38]], start_speed: 10.0}
requests: {model: none}
timing: {duration_s: 16}
planner: {name: admm, grouping: rule, options: {}}
output: {record: false}
