"""Domain types and constants every layer shares; imports nothing else of codrive_cli.

- `states`: vehicle status codes, request states, the standing and parked speeds.
- `bicycle`: the exact discrete kinematic bicycle (plant and planners).
- `boxes`: a vehicle's oriented box and the gap between two boxes (metrics and planners).
"""
