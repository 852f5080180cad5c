"""The world model: vehicle kinematics, sensor field, air-ground channel, costs and the agent
interface, numpy, vectorised over (batch B, UAV I, sensor J).

It imports nothing of the MAVLink side, the radio or the fleet (tests/test_boundaries.py):
the in-process envs and evaluation step it batched, the SITL steps the same code at its
physics rate. The model's equations and constants: docs/model.md.
"""
