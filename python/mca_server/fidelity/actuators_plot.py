"""A hexapod's actuators over a drive: lengths against the strokes, rates against the speed
limit, per algorithm (a figure and a table for ``mca report`` and ``mca demo``)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from mca_server.config import Config
from mca_server.kinematics import hexapod

FloatArray = NDArray[np.float64]


def summary(cfg: Config, commands: FloatArray) -> dict[str, float]:
    """Shortest and longest length, largest |rate|, and the share of the stroke and speed
    used (1 = at a limit) of 19-column commands."""
    h = cfg.hexapod
    assert h is not None
    lengths, rates = hexapod.actuators(cfg, commands)
    neutral = hexapod.actuators(cfg, np.zeros((1, 19)))[0][0]
    up = float(np.max((lengths - neutral) / (h.length_max_m - neutral)))
    down = float(np.max((neutral - lengths) / (neutral - h.length_min_m)))
    speed = float(np.abs(rates).max())
    return {
        "length_min_m": float(lengths.min()),
        "length_max_m": float(lengths.max()),
        "rate_max_m_s": speed,
        "stroke_used": max(up, down),
        "speed_used": speed / h.velocity_m_s,
    }


def png(label: str, cfg: Config, sims: dict[str, FloatArray], plt: Any, stride: int) -> Any:
    """The figure (lengths over rates, one column per algorithm); the caller saves it."""
    h = cfg.hexapod
    assert h is not None
    fig, axs = plt.subplots(2, len(sims), figsize=(6.5 * len(sims), 6.5), squeeze=False)
    for c, (alg, sim) in enumerate(sims.items()):
        lengths, rates = hexapod.actuators(cfg, sim)
        t = sim[::stride, 0]
        for i in range(6):
            axs[0, c].plot(t, lengths[::stride, i], lw=0.9, label=f"l{i + 1}")
            axs[1, c].plot(t, rates[::stride, i], lw=0.9)
        for lim in (h.length_min_m, h.length_max_m):
            axs[0, c].axhline(lim, color="red", ls="--", lw=0.8)
        for lim in (-h.velocity_m_s, h.velocity_m_s):
            axs[1, c].axhline(lim, color="red", ls="--", lw=0.8)
        axs[0, c].set_title(alg)
        axs[0, c].set_ylabel("actuator length [m]")
        axs[1, c].set_ylabel("length rate [m/s]")
        axs[1, c].set_xlabel("t [s]")
        for ax in axs[:, c]:
            ax.grid(alpha=0.3)
    axs[0, 0].legend(loc="upper right", fontsize=8, ncol=3)
    fig.suptitle(f"{label}: hexapod actuators against their stroke and speed (red dashed)")
    fig.tight_layout()
    return fig
