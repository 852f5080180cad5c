"""The application layer: the `uasnet` command and the orchestration of runs.

`uasnet.cli` parses arguments (importing nothing heavy) and reports every user error the
same way; `uasnet.commands.*` hold one subcommand each and import the work they run only
when it runs; `uasnet.mission` wires a SITL mission at the process level. This package may
import every other one; none imports it (tests/test_boundaries.py).
"""
