"""Configs whose tables build in seconds (horizon 2, control horizon 1; every axis an MPC
axis as in the default), for the fidelity tests; tables are cached by config hash."""

from __future__ import annotations

from mca_server import config


def _fast_text() -> str:
    text = config.default_text()
    assert "\nhorizon = 10 " in text and "control_horizon = 2" in text
    text = text.replace("control_horizon = 2", "control_horizon = 1")
    return text.replace("\nhorizon = 10 ", "\nhorizon = 2 ")


#: Appended to a config text: surge and sway without the default's trend (5-D tables).
NO_TREND = "\n[cueing.surge]\nreference_trend_s = 0.0\n[cueing.sway]\nreference_trend_s = 0.0\n"


def fast_config() -> config.Config:
    """Without the default's trend: 5-D tables on surge and sway, located by the tree."""
    return config.loads(_fast_text() + NO_TREND, source="<fast test config>")


def fast_trend_config() -> config.Config:
    """With the default's trend on surge (τ 0.3 s) and sway (0.2 s): 6-D tables, which the
    core locates by the walk (their neighbour lists)."""
    cfg = config.loads(_fast_text(), source="<fast trend config>")
    assert cfg.cueing["surge"].reference_trend_s > 0 and cfg.cueing["sway"].reference_trend_s > 0
    return cfg
