"""Policies over the world model: heuristics, evaluation, (later) learners and export.

`policies.runtime` is the torch-free part the companion computer imports.
"""
