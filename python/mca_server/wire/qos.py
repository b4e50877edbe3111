"""Zenoh QoS of the hot streams (docs/protocol.md §1): clients use the same."""

from __future__ import annotations

from typing import Any

import zenoh

#: Zenoh QoS of the hot streams.
HOT_QOS: dict[str, Any] = {
    "congestion_control": zenoh.CongestionControl.BLOCK,
    "priority": zenoh.Priority.REAL_TIME,
    "express": True,
}
