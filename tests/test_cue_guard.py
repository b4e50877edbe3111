"""The cue guard and the trend's box on the default tables (docs/saturation.md §1): at a
braking onset the MPC's cue keeps the vehicle's sign, and nowhere on the drive does it go
beyond the vehicle by more than the guard's margin; the limits hold."""

from __future__ import annotations

import numpy as np

from mca_server import config
from mca_server.drives import library
from mca_server.fidelity import metrics
from mca_server.online.cue import cue


def test_a_braking_onset_is_cued_the_vehicles_way_within_the_margin() -> None:
    cfg = config.default()
    margin = cfg.cueing["surge"].cue_margin
    assert margin == 0.15
    ((_, vehicle),) = library.expand(["test:braking_stop"])
    sim = cue(cfg, vehicle, algorithm="mpc")
    m = metrics.evaluate(vehicle, sim, cfg)
    surge = m["axes"]["surge"]  # type: ignore[index]
    # before the guard and the trend's box: +3.0 m/s² 0.1 s into a −3 m/s² braking onset
    assert surge["excess_max"] <= margin + 1e-9, surge["excess_max"]
    assert m["summary"]["violations"] == 0  # type: ignore[index]
    t = sim[:, 0]
    veh = metrics.resample_vehicle(vehicle, t)
    onset = int(np.argmax(veh[:, 1] < -1.0))
    window = slice(onset, onset + 300)  # the first 0.3 s of the braking
    assert np.all(sim[window, metrics.OUT_COLUMNS.index("fx")] <= margin + 1e-9)
    assert sim[onset + 299, metrics.OUT_COLUMNS.index("fx")] < -0.5  # and it does cue
