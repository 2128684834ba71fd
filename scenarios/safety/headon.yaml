# yaml-language-server: $schema=../../docs/reference/scenario.schema.json
# Head-on on a shared lane: two vehicles drive towards each other on (almost) the same line.
# `independent` collides; `admm` swerves or brakes.   codrive run scenarios/safety/headon.yaml
name: safety-headon
map: builtin:default          # only used for rendering: the paths are explicit
seed: 0
fleet:
  size: 2
  scripted:
    - {path: [[0, 0], [120, 0]], start_speed: 10.0}
    - {path: [[120, 0.5], [0, 0.5]], start_speed: 10.0}
requests: {model: none}
timing: {duration_s: 20}
planner: {name: admm, grouping: rule, options: {}}
output: {record: false}
