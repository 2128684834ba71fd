"""Human-driven background traffic: the Intelligent Driver Model, pure pursuit steering, and their validation (ring
road, fundamental diagram).

- `idm`: the IDM acceleration (scalar and vectorised kernels), its equilibrium closed forms (gap, speed, the
  fundamental diagram, capacity) and its linear string-stability margin.
- `pursuit`: pure pursuit steering onto a path polyline (Coulter 1992) and its speed-dependent lookahead.
- `ring`: the validation harness: IDM + pure pursuit + the exact bicycle on a circular single-lane road.
- `drive`: the human driver in the closed loop: the obstacle ahead on its route, its controls, its prediction.
- `flows`: background trips (generated over the map or from an OD table) and the map's room for them.
- `sumo_routes`: background trips from SUMO route files (.rou.xml) on the map's SUMO network.
- `options`: the scenario's `traffic` section.
"""
