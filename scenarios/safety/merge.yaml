# yaml-language-server: $schema=../../docs/reference/scenario.schema.json
# Merge: a ramp joins the main lane where a main-lane vehicle arrives at the same time; a third follows.
name: safety-merge
map: builtin:default
seed: 0
fleet:
  size: 3
  scripted:
    - {path: [[-70, 0], [100, 0]], start_speed: 10.0}
    - {path: [[-68.4, -15], [-40, -8], [0, 0], [100, 0]], start_speed: 10.0}
    - {path: [[-90, 0], [100, 0]], start_speed: 10.0}
requests: {model: none}
timing: {duration_s: 16}
planner: {name: admm, grouping: rule, options: {}}
output: {record: false}
