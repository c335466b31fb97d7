"""trajectory-planning service (control host): Jaco2 waypoints → jerk-limited 100 Hz trajectory → setpoints."""
