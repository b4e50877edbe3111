"""Configs whose tables build in seconds (horizon 2, control horizon 1; every axis an MPC
axis as in the default), for the fidelity tests; tables are cached by config hash."""

from __future__ import annotations

from mca_server import config


def _fast_text() -> str:
    text = config.default_text()
    assert "\nhorizon = 10 " in text and "control_horizon = 2" in text
    text = text.replace("control_horizon = 2", "control_horizon = 1")
    return text.replace("\nhorizon = 10 ", "\nhorizon = 2 ")


def fast_config() -> config.Config:
    return config.loads(_fast_text(), source="<fast test config>")


def fast_trend_config() -> config.Config:
    """``fast_config`` with a trend on surge (τ 0.3 s) and sway (0.2 s): 6-D tables, which the
    core locates by the walk (their neighbour lists)."""
    text = _fast_text() + (
        "\n[cueing.surge]\nreference_trend_s = 0.3\n[cueing.sway]\nreference_trend_s = 0.2\n"
    )
    return config.loads(text, source="<fast trend config>")
