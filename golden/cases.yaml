# The golden cases: each runs `codrive run SCENARIO --no-record --set ...` and its summary.json is stored in
# expected/<case>.json. Paths are relative to the repository root; a case whose `map` file is missing is skipped.
#   scenario: the scenario file      set: --set overrides      fast: part of --fast (and of the test suite)
#   map: a map file (--set map=...)  vlm_stub: the vlm dispatcher answered by the project's local stub model
cases:
  default:
    scenario: scenarios/default.yaml
    fast: true

  # paper 20 x 40 on CARLA's Town10HD, once per dispatcher
  paper-20x40-distance_first:
    scenario: scenarios/paper/20x40.yaml
    map: ../shared/maps/Town10HD.xodr
    set: [dispatcher.name=distance_first]
    fast: true
  paper-20x40-fcfs:
    scenario: scenarios/paper/20x40.yaml
    map: ../shared/maps/Town10HD.xodr
    set: [dispatcher.name=fcfs]
  paper-20x40-idle_first:
    scenario: scenarios/paper/20x40.yaml
    map: ../shared/maps/Town10HD.xodr
    set: [dispatcher.name=idle_first]
  paper-20x40-mixed_first:
    scenario: scenarios/paper/20x40.yaml
    map: ../shared/maps/Town10HD.xodr
    set: [dispatcher.name=mixed_first]
  paper-20x40-optimal:
    scenario: scenarios/paper/20x40.yaml
    map: ../shared/maps/Town10HD.xodr
    set: [dispatcher.name=optimal]
  paper-20x40-insertion:
    scenario: scenarios/paper/20x40.yaml
    map: ../shared/maps/Town10HD.xodr
    set: [dispatcher.name=insertion]
  paper-20x40-rtv:
    scenario: scenarios/paper/20x40.yaml
    map: ../shared/maps/Town10HD.xodr
    set: [dispatcher.name=rtv]
  paper-20x40-vlm:
    scenario: scenarios/paper/20x40.yaml
    map: ../shared/maps/Town10HD.xodr
    set: [dispatcher.name=vlm, "vlm.image_px=[320, 240]", vlm.retries=0, vlm.timeout_s=120]
    vlm_stub: true

  city-200-10min:
    scenario: scenarios/city/city-200.yaml
    set: [timing.duration_s=600]
  helsinki-5min:
    scenario: scenarios/city/helsinki.yaml
    set: [timing.duration_s=300]

  # pooled: the pooling sweep's settings (scenarios/sweeps/pooling.yaml), rtv at capacity 4 with LP rebalancing;
  # the independent planner takes none of city-200's admm options
  pooled-rtv:
    scenario: scenarios/city/city-200.yaml
    set: [dispatcher.name=rtv, dispatcher.distance=road, fleet.capacity=4, fleet.size=150, timing.duration_s=600,
          timing.dispatch_period_s=30.0, service.max_wait_s=300.0, service.max_detour_ratio=2.0,
          service.max_delay_s=600.0, rebalancing.name=lp, rebalancing.period_s=60.0, rebalancing.cell_m=500.0,
          planner.name=independent, "planner.options={}"]

  safety-crossing:
    scenario: scenarios/safety/crossing.yaml
    fast: true
  safety-grid50:
    scenario: scenarios/safety/grid50.yaml
  safety-headon:
    scenario: scenarios/safety/headon.yaml
    fast: true
  safety-junction8:
    scenario: scenarios/safety/junction8.yaml
    fast: true
  safety-merge:
    scenario: scenarios/safety/merge.yaml
    fast: true
