"""The simulated autopilot's MAVLink side: one PX4-flavoured vehicle endpoint per UAV."""
