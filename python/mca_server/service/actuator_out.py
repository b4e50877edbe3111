"""A hexapod server's actuator stream as its log holds it: the set-points against the
config's strokes and speed (the stream itself is the data plane's, ``mca_link``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mca_server.config import Config
from mca_server.wire.actuators import actuator_command_array


def log_summary(log: Path, cfg: Config) -> dict[str, Any]:
    """The actuator set-points of a server log against the config's strokes and speed."""
    from mca_server.log.replay import decode

    h = cfg.hexapod
    assert h is not None
    got = actuator_command_array(decode(log).log.topic("/platform/actuators").data)
    if len(got) == 0:
        return {"published": 0, "violations": 0}
    lengths, rates = got["length"], got["length_rate"]
    bad = (lengths < h.length_min_m) | (lengths > h.length_max_m)
    bad |= np.abs(rates) > h.velocity_m_s
    return {
        "published": len(got),
        "length_min_m": round(float(lengths.min()), 4),
        "length_max_m": round(float(lengths.max()), 4),
        "rate_max_m_s": round(float(np.abs(rates).max()), 4),
        "stroke_m": [h.length_min_m, h.length_max_m],
        "velocity_m_s": h.velocity_m_s,
        "violations": int(bad.any(axis=1).sum()),
    }
