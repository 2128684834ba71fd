"""Fleet simulation: vehicle dynamics, requests, and the closed-loop episode."""
