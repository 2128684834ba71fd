"""Pooled service: stop schedules, road travel times and distances, insertion feasibility, service metrics."""
