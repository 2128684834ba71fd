# yaml-language-server: $schema=../../docs/reference/scenario.schema.json
# Dense grid: 5 east-west and 5 south-north roads 50 m apart; 25 eastbound and 25 northbound vehicles,
# placed so that an eastbound and a northbound vehicle reach each junction they cross at the same moment.
name: safety-grid50
map: builtin:default
seed: 0
fleet:
  size: 50
  scripted:
    - {path: [[-75, -1.75], [85, -1.75]], start_speed: 10.0}
    - {path: [[-25, -1.75], [135, -1.75]], start_speed: 10.0}
    - {path: [[25, -1.75], [185, -1.75]], start_speed: 10.0}
    - {path: [[75, -1.75], [235, -1.75]], start_speed: 10.0}
    - {path: [[125, -1.75], [285, -1.75]], start_speed: 10.0}
    - {path: [[-75, 48.25], [85, 48.25]], start_speed: 10.0}
    - {path: [[-25, 48.25], [135, 48.25]], start_speed: 10.0}
    - {path: [[25, 48.25], [185, 48.25]], start_speed: 10.0}
    - {path: [[75, 48.25], [235, 48.25]], start_speed: 10.0}
    - {path: [[125, 48.25], [285, 48.25]], start_speed: 10.0}
    - {path: [[-75, 98.25], [85, 98.25]], start_speed: 10.0}
    - {path: [[-25, 98.25], [135, 98.25]], start_speed: 10.0}
    - {path: [[25, 98.25], [185, 98.25]], start_speed: 10.0}
    - {path: [[75, 98.25], [235, 98.25]], start_speed: 10.0}
    - {path: [[125, 98.25], [285, 98.25]], start_speed: 10.0}
    - {path: [[-75, 148.25], [85, 148.25]], start_speed: 10.0}
    - {path: [[-25, 148.25], [135, 148.25]], start_speed: 10.0}
    - {path: [[25, 148.25], [185, 148.25]], start_speed: 10.0}
    - {path: [[75, 148.25], [235, 148.25]], start_speed: 10.0}
    - {path: [[125, 148.25], [285, 148.25]], start_speed: 10.0}
    - {path: [[-75, 198.25], [85, 198.25]], start_speed: 10.0}
    - {path: [[-25, 198.25], [135, 198.25]], start_speed: 10.0}
    - {path: [[25, 198.25], [185, 198.25]], start_speed: 10.0}
    - {path: [[75, 198.25], [235, 198.25]], start_speed: 10.0}
    - {path: [[125, 198.25], [285, 198.25]], start_speed: 10.0}
    - {path: [[1.75, -75], [1.75, 85]], start_speed: 10.0}
    - {path: [[1.75, -25], [1.75, 135]], start_speed: 10.0}
    - {path: [[1.75, 25], [1.75, 185]], start_speed: 10.0}
    - {path: [[1.75, 75], [1.75, 235]], start_speed: 10.0}
    - {path: [[1.75, 125], [1.75, 285]], start_speed: 10.0}
    - {path: [[51.75, -75], [51.75, 85]], start_speed: 10.0}
    - {path: [[51.75, -25], [51.75, 135]], start_speed: 10.0}
    - {path: [[51.75, 25], [51.75, 185]], start_speed: 10.0}
    - {path: [[51.75, 75], [51.75, 235]], start_speed: 10.0}
    - {path: [[51.75, 125], [51.75, 285]], start_speed: 10.0}
    - {path: [[101.75, -75], [101.75, 85]], start_speed: 10.0}
    - {path: [[101.75, -25], [101.75, 135]], start_speed: 10.0}
    - {path: [[101.75, 25], [101.75, 185]], start_speed: 10.0}
    - {path: [[101.75, 75], [101.75, 235]], start_speed: 10.0}
    - {path: [[101.75, 125], [101.75, 285]], start_speed: 10.0}
    - {path: [[151.75, -75], [151.75, 85]], start_speed: 10.0}
    - {path: [[151.75, -25], [151.75, 135]], start_speed: 10.0}
    - {path: [[151.75, 25], [151.75, 185]], start_speed: 10.0}
    - {path: [[151.75, 75], [151.75, 235]], start_speed: 10.0}
    - {path: [[151.75, 125], [151.75, 285]], start_speed: 10.0}
    - {path: [[201.75, -75], [201.75, 85]], start_speed: 10.0}
    - {path: [[201.75, -25], [201.75, 135]], start_speed: 10.0}
    - {path: [[201.75, 25], [201.75, 185]], start_speed: 10.0}
    - {path: [[201.75, 75], [201.75, 235]], start_speed: 10.0}
    - {path: [[201.75, 125], [201.75, 285]], start_speed: 10.0}
requests: {model: none}
timing: {duration_s: 20}
planner: {name: admm, grouping: rule, options: {}}
output: {record: false}
