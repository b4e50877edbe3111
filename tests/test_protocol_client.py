"""A client written from docs/protocol.md alone: a fresh eclipse-zenoh session with the
config of §0 (read from the document), ``struct`` for the messages, nothing of mca.

The client runs in a process of its own and checks that ``mca_server`` was never imported.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

from service_helpers import free_port, service_table, start_server, stop, write_config

DOC = Path(__file__).resolve().parent.parent / "docs" / "protocol.md"

CLIENT = r"""
import json, struct, sys, time
import zenoh

conf_text, rig = sys.argv[1], sys.argv[2]
base = f"mca/{rig}"
out = {}
# zenoh's default config finds no server (multicast scouting, no endpoint): no reply
s = zenoh.open(zenoh.Config())
out["default_replies"] = len(list(s.get(f"{base}/config", timeout=1.0)))
s.close()
s = zenoh.open(zenoh.Config.from_json5(conf_text))
replies = [r.ok for r in s.get(f"{base}/config", timeout=5.0) if r.ok is not None]
doc = json.loads(replies[0].payload.to_string()) if replies else {}
out["config_keys"] = sorted(doc)
out["supervisor_keys"] = sorted(doc.get("config", {}).get("supervisor", {}))
commands, statuses = [], []
s.declare_subscriber(f"{base}/platform/command", lambda x: commands.append(x.payload.to_bytes()))
s.declare_subscriber(f"{base}/status", lambda x: statuses.append(json.loads(x.payload.to_string())))
pub = s.declare_publisher(f"{base}/vehicle/motion", express=True,
                          congestion_control=zenoh.CongestionControl.BLOCK,
                          priority=zenoh.Priority.REAL_TIME)
time.sleep(0.5)
for seq in range(1, 201):
    pub.put(struct.pack("<4sB7xQq3d3d", b"\0\1\0\0", 1, seq, time.monotonic_ns(),
                        1.5, 0.0, 9.81, 0.0, 0.0, 0.1))
    time.sleep(0.001)
pub.put(b"\0\1\0\0 not a vehicle motion")
time.sleep(0.5)
cmds = [struct.unpack("<4sBB6xQQqQ19d", c) for c in commands if len(c) == 196]
out["commands"] = len(cmds)
out["last_input_seq"] = max((c[6] for c in cmds), default=0)
out["status"] = statuses[-1] if statuses else {}
s.close()
out["mca_imported"] = any(m.startswith("mca_server") for m in sys.modules)
print(json.dumps(out))
"""


def _doc_client_config(port: int) -> str:
    """The JSON5 block of protocol.md §0, pointed at the test's port."""
    section = DOC.read_text().split("## 0. Connecting")[1].split("## 1.")[0]
    block = re.search(r"```json5\n(.*?)```", section, re.S)
    assert block, "protocol.md §0 has no json5 block"
    assert "tcp/127.0.0.1:7447" in block.group(1)
    return block.group(1).replace("tcp/127.0.0.1:7447", f"tcp/127.0.0.1:{port}")


def test_a_fresh_zenoh_client_with_the_documented_config(tmp_path: Path) -> None:
    port, rig = free_port(), f"doc{os.getpid()}"
    cfg = write_config(tmp_path, rig)
    server, _ = start_server(cfg, service_table(), tmp_path / "s.mcap",
                             f"tcp/127.0.0.1:{port}", tmp_path)  # fmt: skip
    try:
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        res = subprocess.run([sys.executable, "-c", CLIENT, _doc_client_config(port), rig],
                             capture_output=True, text=True, timeout=60, env=env)  # fmt: skip
    finally:
        assert stop(server) == 0
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["default_replies"] == 0
    assert not out["mca_imported"]
    # the config reply's keys, as §4 lists them
    keys = "version prefix rig config_hash table_path table_hash tick_rate_hz pid config"
    assert out["config_keys"] == sorted(keys.split())
    assert "stale_timeout_s" in out["supervisor_keys"]
    assert out["commands"] > 100 and out["last_input_seq"] == 200
    st = out["status"]
    assert st["rejected_malformed"] == 1 and st["inputs_received"] == 200, st
    assert st["counters"]["accepted"] == 200
