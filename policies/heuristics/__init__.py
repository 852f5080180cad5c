"""Non-learning policies: the thesis' baselines and strong greedy heuristics."""
