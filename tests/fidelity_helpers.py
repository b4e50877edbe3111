"""A config whose tables build in seconds (horizon 2, control horizon 1; every axis an MPC
axis as in the default), for the fidelity tests. Its table is cached by config hash."""

from __future__ import annotations

from mca_server import config


def fast_config() -> config.Config:
    text = config.default_text()
    assert "\nhorizon = 10 " in text and "control_horizon = 2" in text
    text = text.replace("control_horizon = 2", "control_horizon = 1")
    text = text.replace("\nhorizon = 10 ", "\nhorizon = 2 ")
    return config.loads(text, source="<fast test config>")
