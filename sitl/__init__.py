"""The simulated world (sensor field, channel, vehicles) and, later, the simulated autopilot."""
