"""The traffic mechanisms round the paper's planner (planning/admm/), each its own option section, all off in the
paper's setting but held vehicles and the safety net.

Per planning cycle, in the order cooperative.AdmmPlanner runs them:
  1. held vehicles (`safety.held_vehicles`, options `hold`): parked ones, and standing ones whose own plan is
     blocked, hold still as fixed obstacles;
  2. creep (`creep.py`, options `creep`): a vehicle locked by standing ones edges past them at body clearance;
  3. back-off (`backoff.py`, options `backoff`): a vehicle whose body blocks a locked partner reverses straight,
     with the cars queued behind it, then yields for `backoff.yield_s`;
  4. group_conflicts (cooperative.py): moving vehicles whose tracking plans conflict share a subgraph;
  5. the starts of each component's solve (`starts.py`): the iLQR plans, the yielding start (options
     `yield_start`) and the braking start, the best result kept;
  6. the safety net (`safety.safety_net`, options `safety_net`): the vehicles of pairs still violated after
     planning brake, with the followers that braking endangers.
The large-component caps and the stall stop are options of the re-linearisation loop itself (options `admm`).
Their per-vehicle state across cycles (how long each has stood, who creeps or backs off, how far) has one owner,
`state.TrafficState`; each cycle reports its decisions as a typed `base.TrafficReport` on the PlanResult.
"""
