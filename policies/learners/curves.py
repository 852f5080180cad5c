"""The learning curve of a training run (matplotlib PNG)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from scenarios.files import atomic_path


def moving_average(values: Sequence[float], window: int) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    if len(v) == 0:
        return v
    w = max(1, min(window, len(v)))
    c = np.cumsum(np.insert(v, 0, 0.0))
    out = np.empty(len(v))
    for k in range(len(v)):
        lo = max(0, k + 1 - w)
        out[k] = (c[k + 1] - c[lo]) / (k + 1 - lo)
    return out


def plot_learning_curves(
    curves: Mapping[str, Sequence[float]], out: str | Path, title: str, ylabel: str
) -> Path:
    """Cost per episode of each named run, raw (faint) and as a moving average."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for name, values in curves.items():
        x = np.arange(len(values))
        (line,) = ax.plot(x, moving_average(values, max(1, len(values) // 20)), label=name)
        ax.plot(x, values, color=line.get_color(), alpha=0.2, linewidth=0.8)
    ax.set_xlabel("episode")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    out = Path(out)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return out
