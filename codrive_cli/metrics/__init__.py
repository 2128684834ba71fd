"""Episode metrics: paper metrics, peer metrics, and vehicle geometry."""
