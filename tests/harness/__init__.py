"""Shared test harnesses, imported as modules (`from tests.harness.sitl import Sim`).

paths (the repository's directories), ports (free loopback UDP ports), world (world-model
scenario builders and random actions), sitl (a lockstep fleet and a pymavlink GCS, a
real-time fleet), bridge (the companion side on a lockstep or real-time fleet), radio (the
sensor-radio endpoint and its in-process reference), mission (`uasnet mission run`
subprocesses). The conftest.py files hold only fixtures.
"""
