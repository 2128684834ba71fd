"""Pooled dispatch: the `insertion` and `rtv` dispatchers over service/, and idle-vehicle rebalancing."""
