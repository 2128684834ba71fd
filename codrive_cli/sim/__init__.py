"""Fleet simulation: the closed-loop episode (episode.py) and its stages: requests, dispatch, routing, junctions
and following, planning, the plant step (core.bicycle), serving, pooling and rebalancing, outputs."""
