"""Learners (torch): one readable file per algorithm family with its documented dataclass
config (dqn.py: MADRL-SA, its thesis-literal form and DRL-SA), and the parts they share:
networks.py, replay.py, export.py (uasnet-policy/1 ONNX files), curves.py, and runs.py
(`uasnet train` / `uasnet export`: run folders, checkpoints, resume)."""
