"""The secured example (examples/zenoh-secure): mutual TLS, user/password and an ACL on the
server (a zenoh router). Real certificates from the example's openssl script, the real
server process, real client sessions: the simulator may only publish vehicle motion, the
operator may call control, a wrong certificate or password is refused."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from mca_server import config
from mca_server.wire import protocol
from service_helpers import BASE_CONFIG, free_port, service_table, start_server, stop

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "zenoh-secure"


@pytest.fixture(scope="module")
def secure_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    d = tmp_path_factory.mktemp("secure")
    port = free_port()
    for f in EXAMPLE.iterdir():
        if f.suffix in (".json5", ".txt", ".toml", ".sh"):
            text = f.read_text().replace("127.0.0.1:7448", f"127.0.0.1:{port}")
            if f.name == "secure.toml":  # the example's [service] on the tests' base config
                text = BASE_CONFIG.read_text() + text[text.index("[service]") :]
            (d / f.name).write_text(text)
    subprocess.run(["bash", str(d / "gen_certs.sh"), str(d / "certs")], check=True,
                   capture_output=True)  # fmt: skip
    return d, port


def _session(d: Path, who: str, **override: object) -> zenoh.Session:
    conf = zenoh.Config.from_file(str(d / f"{who}.json5"))
    for key, value in override.items():
        conf.insert_json5(key.replace(".", "/"), json.dumps(value))
    return zenoh.open(conf)


def test_secured_server_acl(
    secure_dir: tuple[Path, int], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    d, _port = secure_dir
    monkeypatch.chdir(d)  # the example's certificate paths are relative to the working dir
    rig = "rig1"
    toml = (d / "secure.toml").read_text() + f'log_dir = "{tmp_path}"\n'
    (d / "secure.toml").write_text(toml)
    cfg = config.load(d / "secure.toml")
    assert cfg.service.zenoh_config == "server.json5" and cfg.service.rig == rig
    server, doc = start_server(d / "secure.toml", service_table(), tmp_path / "s.mcap", None,
                               tmp_path, cwd=d)  # fmt: skip
    sim = _session(d, "simulator")
    op = _session(d, "operator")
    plat = _session(d, "platform")
    try:
        got: list[bytes] = []
        plat.declare_subscriber(f"mca/{rig}/platform/command", lambda s: got.append(
            s.payload.to_bytes()))  # fmt: skip
        status: list[dict[str, object]] = []
        op.declare_subscriber(f"mca/{rig}/status", lambda s: status.append(
            json.loads(s.payload.to_string())))  # fmt: skip
        time.sleep(0.5)
        pub = sim.declare_publisher(f"mca/{rig}/vehicle/motion")
        fake = protocol.encode_platform_command(2, 999_999_999, 0, 0, 0, [0.5] * 19)
        for i in range(1, 301):
            pub.put(protocol.encode_vehicle_motion(i, time.monotonic_ns(), [0, 0, 9.81], [0] * 3))
            sim.put(f"mca/{rig}/platform/command", fake)  # not allowed: dropped by the ACL
            time.sleep(0.001)
        # the simulator may not call control: its query never reaches the queryable
        assert list(sim.get(f"mca/{rig}/control", payload="estop", timeout=1.0)) == []
        # the operator may
        replies = list(op.get(f"mca/{rig}/control", payload="engage", timeout=3.0))
        assert len(replies) == 1 and replies[0].ok is not None
        assert json.loads(replies[0].ok.payload.to_string())["request"] == "engage"
        time.sleep(0.3)
        assert status and int(status[-1]["inputs_received"]) >= 300  # type: ignore[call-overload]
    finally:
        for s in (sim, op, plat):
            s.close()  # type: ignore[no-untyped-call]
        assert stop(server) == 0
    cmds = protocol.platform_command_array(b"".join(got))
    assert len(cmds) > 300
    assert not np.any(cmds["seq"] == 999_999_999), "a simulator's command reached the platform"
    assert np.all(np.diff(cmds["seq"].astype(np.int64)) == 1)
    assert doc["rig"] == rig


@pytest.mark.parametrize(
    "override",
    [
        {"transport.link.tls.connect_certificate": "certs/rogue.pem",
         "transport.link.tls.connect_private_key": "certs/rogue.key"},
        {"transport.auth.usrpwd.password": "wrong-password"},
    ],
    ids=["wrong-certificate", "wrong-password"],
)  # fmt: skip
def test_refused(
    secure_dir: tuple[Path, int], monkeypatch: pytest.MonkeyPatch, override: dict[str, object]
) -> None:
    d, _port = secure_dir
    monkeypatch.chdir(d)
    router = zenoh.open(zenoh.Config.from_file(str(d / "server.json5")))
    try:
        ok = _session(d, "simulator", **{"connect.timeout_ms": 1000})
        ok.close()  # type: ignore[no-untyped-call]  # the right credentials connect
        with pytest.raises(zenoh.ZError, match="Unable to connect"):
            _session(d, "simulator", **{"connect.timeout_ms": 1000, **override})
    finally:
        router.close()  # type: ignore[no-untyped-call]


def test_zenoh_config_pass_through_and_tuning(tmp_path: Path) -> None:
    """A user's zenoh file is used as is (mode, endpoints, TLS...); mca's latency settings
    are added only where the file does not choose a value; a bad file names itself."""
    from mca_server.errors import ConfigError
    from mca_server.service.zenoh_config import server_config

    f = tmp_path / "z.json5"
    f.write_text('{ mode: "router", listen: { endpoints: ["tcp/127.0.0.1:0"] },'
                 ' transport: { link: { tx: { queue: { size: { data: 3 } } } } } }')  # fmt: skip
    conf = server_config(f)
    assert json.loads(conf.get_json("mode")) == "router"
    assert json.loads(conf.get_json("transport/link/tx/queue/size/data")) == 3  # the user's
    assert json.loads(conf.get_json("transport/link/tx/queue/size/real_time")) == 16  # ours
    default = server_config(None)
    assert json.loads(default.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(default.get_json("scouting/multicast/enabled")) is False
    with pytest.raises(ConfigError, match="no such file"):
        server_config(tmp_path / "missing.json5")
    (tmp_path / "bad.json5").write_text("{ mode: ")
    with pytest.raises(ConfigError, match=r"bad\.json5"):
        server_config(tmp_path / "bad.json5")


def test_no_ghost_rig_and_no_borrowed_password(
    secure_dir: tuple[Path, int], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Only the server (the router's own session) declares ``mca/<rig>/alive``: a platform or
    operator token is refused on ingress. A subject needs its certificate AND its user: the
    platform certificate with the simulator's password gets no right at all."""
    d, _port = secure_dir
    monkeypatch.chdir(d)
    router = zenoh.open(zenoh.Config.from_file(str(d / "server.json5")))
    sessions: list[zenoh.Session] = []
    try:
        server_token = router.liveliness().declare_token("mca/rig1/alive")
        heard: list[bytes] = []
        router.declare_subscriber("mca/**", lambda s: heard.append(s.payload.to_bytes()))
        op, plat, sim = (_session(d, who) for who in ("operator", "platform", "simulator"))
        borrowed = {"transport.auth.usrpwd.user": "simulator",
                    "transport.auth.usrpwd.password": "sim-change-me"}  # fmt: skip
        thief = _session(d, "platform", **borrowed)
        sessions += [op, plat, sim, thief]
        ghosts = [plat.liveliness().declare_token("mca/ghost/alive"),
                  op.liveliness().declare_token("mca/rig2/alive")]  # fmt: skip
        time.sleep(0.5)

        def alive(s: zenoh.Session) -> list[str]:
            replies = s.liveliness().get("mca/*/alive", timeout=2.0)
            return sorted(str(r.ok.key_expr) for r in replies if r.ok is not None)

        assert alive(router) == ["mca/rig1/alive"]  # no client token got in
        # each client sees the server's token and no other client's (its own may be answered
        # locally, or not, as zenoh's timing goes: not a security property)
        assert "mca/rig1/alive" in alive(op) and set(alive(op)) <= {
            "mca/rig1/alive",
            "mca/rig2/alive",
        }
        assert "mca/rig1/alive" in alive(plat)
        assert set(alive(plat)) <= {"mca/ghost/alive", "mca/rig1/alive"}
        for i in range(20):
            thief.put("mca/rig1/vehicle/motion", b"thief %d" % i)  # dropped: no subject
            sim.put("mca/rig1/vehicle/motion", b"sim %d" % i)
        time.sleep(0.5)
        assert heard and all(h.startswith(b"sim ") for h in heard), heard[:3]
        del ghosts, server_token
    finally:
        for s in sessions:
            s.close()  # type: ignore[no-untyped-call]
        router.close()  # type: ignore[no-untyped-call]
