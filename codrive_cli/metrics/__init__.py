"""Episode metrics: paper metrics, peer metrics, and gaps and collisions between vehicles."""
