"""The core's per-tick rows (``Engine.drain``'s ``TICK_COLUMNS``) as logged ``TickTiming``
records."""

from __future__ import annotations

from mca_server.wire import protocol


def _tick_columns() -> dict[str, int]:
    try:
        from mca_server import _core as core

        names = tuple(core.TICK_COLUMNS)
    except (ImportError, AttributeError):
        names = TICK_COLUMNS_DOC
    return {n: i for i, n in enumerate(names)}


#: TICK_COLUMNS as documented in PY_CORE_API (used if the core is not importable).
TICK_COLUMNS_DOC = (
    "tick", "t_s", "deadline_ns", "start_ns", "end_ns", "lateness_us", "compute_us", "state",
    "input_seq", "input_receive_ns", "region_surge", "region_sway", "region_heave",
    "region_yaw", "inside_mask", "bound_surge", "bound_sway", "bound_heave", "bound_yaw",
    "tilt_bound_surge", "tilt_bound_sway",
)  # fmt: skip
TICK_INDEX = _tick_columns()


def encode_tick(t: list[float], publish_ns: int) -> bytes:
    c = TICK_INDEX
    return protocol.encode_tick_timing(
        int(t[c["state"]]), int(t[c["inside_mask"]]), int(t[c["tick"]]), int(t[c["input_seq"]]),
        int(t[c["deadline_ns"]]), int(t[c["start_ns"]]), int(t[c["end_ns"]]),
        int(t[c["input_receive_ns"]]), publish_ns, t[c["lateness_us"]], t[c["compute_us"]],
        [int(t[c[f"region_{a}"]]) for a in ("surge", "sway", "heave", "yaw")],
        [int(t[c[f"bound_{a}"]]) for a in ("surge", "sway", "heave", "yaw")],
        [int(t[c["tilt_bound_surge"]]), int(t[c["tilt_bound_sway"]])],
    )  # fmt: skip
