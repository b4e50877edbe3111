"""Config: defaults load, every error names the key, the value and the allowed range; hash."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from mca_server import ConfigError, config

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = config.default_text()


def load_with(extra: str, drop: str = "") -> config.Config:
    """The default config text with ``drop`` removed and ``extra`` prepended."""
    text = DEFAULT.replace(drop, "") if drop else DEFAULT
    assert not drop or drop in DEFAULT
    return config.loads(extra + "\n" + text, source="t.toml")


def error_of(extra: str, drop: str = "") -> str:
    with pytest.raises(ConfigError) as info:
        load_with(extra, drop)
    message = str(info.value)
    assert "\n" not in message and message.startswith("t.toml: ")
    return message


MPC_SECTION = (
    "[mpc]\nsample_time_s = 0.1\nhorizon = 10          # 1 s (the seed: 5; with a reference "
    "predictor, docs/fidelity.md)\ncontrol_horizon = 2\nc_v = 1.0\nc_u = 0.45\n"
)


def mpc_error(body: str) -> str:
    return error_of("[mpc]\n" + body, drop=MPC_SECTION)


def test_default_config_has_the_seed_settings() -> None:
    cfg = config.default()
    # the seed's N = 5 grown to 10 with a reference predictor (docs/fidelity.md): sway a
    # decaying level and a trend, surge the seed's constant level and a trend
    assert (cfg.mpc.horizon, cfg.mpc.control_horizon) == (10, 2)
    assert cfg.cueing["sway"].reference_decay == 0.9
    assert cfg.cueing["surge"].reference_decay == cfg.cueing["heave"].reference_decay == 1.0
    assert cfg.cueing["yaw"].reference_decay == 1.0
    trend_s = [cfg.cueing[a].reference_trend_s for a in config.CUEING_AXES]
    assert trend_s == [0.3, 0.2, 0.0, 0.0]
    assert (cfg.cueing["surge"].braking_time_s, cfg.cueing["sway"].braking_time_s) == (1.5, 0.3)
    assert (cfg.mpc.c_v, cfg.mpc.c_u, cfg.mpc.sample_time_s) == (1.0, 0.45, 0.1)
    assert cfg.translation["surge"].position_m == 2.6
    pitch = cfg.rotation["pitch"]
    assert pitch.angle_rad == math.radians(12.0) and pitch.rate_rad_s == math.radians(6.0)
    assert pitch.acceleration_rad_s2 == math.radians(11.0)
    assert [cfg.cueing[a].model for a in config.CUEING_AXES] == ["2dof", "2dof", "1dof", "1dof"]
    assert cfg.cueing["surge"].tilt == "pitch" and cfg.cueing["sway"].tilt == "roll"
    assert cfg.cueing["heave"].tilt is None
    assert config.resolve(None) == cfg


def test_unknown_keys_name_the_key_and_the_allowed_keys() -> None:
    assert "unknown key '<top>.foo' (allowed: braking, cueing" in error_of("[foo]\nx = 1")
    msg = mpc_error("horizont = 5")
    assert "unknown key 'mpc.horizont'" in msg and "horizon" in msg.split("allowed:")[1]
    msg = error_of("[cueing.heave]\ntilt_braking_time_s = 1.0")
    assert "unknown key 'cueing.heave.tilt_braking_time_s'" in msg
    msg = error_of("[platform.surge]\npos = 1.0", drop="[platform.surge]\n")
    assert "unknown key 'platform.surge.pos'" in msg


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        ('horizon = "five"', "'mpc.horizon' = 'five' must be an integer in [1, 60]"),
        ("horizon = 5.0", "'mpc.horizon' = 5.0 must be an integer in [1, 60]"),
        ("c_v = true", "'mpc.c_v' = True must be a number in [0.01, 10.0]"),
        ("c_u = [1]", "'mpc.c_u' = [1] must be a number in [0.01, 10.0]"),
    ],
)
def test_wrong_type_names_key_value_and_range(body: str, expected: str) -> None:
    assert expected in mpc_error(body)


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        ("c_u = 11.0", "'mpc.c_u' = 11.0 is out of range [0.01, 10.0]"),
        ("horizon = 0", "'mpc.horizon' = 0 is out of range [1, 60]"),
        ("sample_time_s = 2.0", "'mpc.sample_time_s' = 2.0 is out of range [0.001, 1.0] s"),
        ("gravity_m_s2 = -9.81", "'mpc.gravity_m_s2' = -9.81 is out of range [9.0, 10.5] m/s^2"),
    ],
)
def test_out_of_range_names_key_value_and_range(body: str, expected: str) -> None:
    assert expected in mpc_error(body)


def test_out_of_range_in_other_sections() -> None:
    msg = error_of(
        "[platform.surge]\nposition = 200.0\nvelocity = 1.5\nacceleration = 5.0",
        drop="[platform.surge]\nposition = 2.6        # m\nvelocity = 1.5        "
        "# m/s\nacceleration = 5.0    # m/s^2\n",
    )
    assert "'platform.surge.position' = 200.0 is out of range [0.001, 100.0] m" in msg
    msg = error_of("[cueing.sway.weights]\nlin_acc = 0.0")
    assert "'cueing.sway.weights.lin_acc' = 0.0 is out of range [1e-09, 1000000.0]" in msg
    msg = error_of("[engine]\ntick_rate_hz = 5.0")
    assert "'engine.tick_rate_hz' = 5.0 is out of range [10.0, 10000.0] Hz" in msg


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_non_finite_is_rejected(value: str) -> None:
    msg = mpc_error(f"c_u = {value}")
    allowed = "allowed: a number in [0.01, 10.0]"
    assert f"'mpc.c_u' = {value.lstrip('+')} is not finite; {allowed}" in msg


def test_control_horizon_beyond_horizon() -> None:
    msg = mpc_error("horizon = 3\ncontrol_horizon = 4")
    assert "'mpc.control_horizon' = 4 must be <= 'mpc.horizon' = 3" in msg


def test_bad_model_for_an_axis() -> None:
    assert "'cueing.heave.model' = '2dof' needs a tilt axis" in error_of(
        '[cueing.heave]\nmodel = "2dof"'
    )
    assert "'cueing.yaw.model' = '2dof' needs a tilt axis" in error_of(
        '[cueing.yaw]\nmodel = "2dof"'
    )
    msg = error_of('[cueing.surge]\nmodel = "3dof"')
    assert "'cueing.surge.model' = '3dof' is not one of 2dof, 1dof, washout, off" in msg
    msg = error_of("[cueing.surge]\nmodel = 2")
    assert "'cueing.surge.model' = 2 must be one of" in msg
    assert "'braking.law' = 'eq15' is not one of table2, eq14" in error_of(
        '[braking]\nlaw = "eq15"'
    )


def test_missing_platform_limit() -> None:
    msg = error_of("", drop="position = 0.25\n")
    assert "missing key 'platform.heave.position'" in msg
    assert "allowed: a number in [0.001, 100.0] m" in msg
    msg = error_of("", drop="[platform.yaw]\nangle = 25.0\nrate = 15.0\nacceleration = 60.0\n")
    assert "missing key 'platform.yaw.angle'" in msg and "[0.01, 90.0] deg" in msg


def test_section_of_the_wrong_kind_and_bad_toml() -> None:
    with pytest.raises(ConfigError, match="'mpc' must be a table, got 3"):
        config.loads("mpc = 3\n" + DEFAULT.replace(MPC_SECTION, ""))
    with pytest.raises(ConfigError, match=r"x\.toml: invalid TOML"):
        config.loads("x = [", source="x.toml")
    with pytest.raises(ConfigError, match=r"cannot read config '.*nope\.toml'"):
        config.load(ROOT / "nope.toml")
    with pytest.raises(ConfigError, match=r"'service\.prefix' = 'a/\*'"):
        load_with('[service]\nprefix = "a/*"')


def test_degrees_in_files_radians_in_config() -> None:
    cfg = load_with("[cueing.yaw]\nreference_limit = 45.0")
    assert cfg.cueing["yaw"].reference_limit == math.radians(45.0)
    assert cfg.cueing["heave"].reference_limit == 4.0  # m/s^2, not converted


def test_hash_is_stable_and_sensitive(tmp_path: Path) -> None:
    a, b = config.default(), config.loads(DEFAULT, source="other.toml", base_dir="/elsewhere")
    assert a.hash == b.hash and len(a.hash) == 64  # source and base dir are not part of it
    assert a.hash == config.default().hash
    path = tmp_path / "c.toml"
    path.write_text(DEFAULT)
    assert config.load(path).hash == a.hash
    changed = [
        config.loads(DEFAULT.replace("c_u = 0.45", "c_u = 0.46")),
        config.loads(DEFAULT.replace("position = 2.6", "position = 2.5", 1)),
        load_with("[cueing.surge.weights]\ntilt_rate = 0.51"),
        load_with('[service]\nrig = "rig2"'),
    ]
    hashes = {c.hash for c in changed}
    assert len(hashes) == len(changed) and a.hash not in hashes
    # explicit default values do not change the hash
    assert load_with("[cueing.heave]\nbraking_time_s = 0.5").hash == a.hash
    # the hash is of the JSON of to_dict(), which survives a JSON round trip exactly
    assert json.loads(json.dumps(a.to_dict())) == a.to_dict()


def test_schema_covers_every_key() -> None:
    schema = config.schema()
    assert "mpc" in schema and "horizon" in schema["mpc"]
    for section, keys in schema.items():
        for name, key in keys.items():
            assert key.doc or key.unit, f"{section}.{name} has no documentation"


def test_config_docs_are_generated_from_the_schema() -> None:
    run = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "gen_config_docs.py"), "--check"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    text = (ROOT / "docs" / "config.md").read_text()
    for section, keys in config.schema().items():
        assert f"## `[{section}]`" in text
        assert all(f"| `{name}` |" in text for name in keys)


def test_a_per_axis_default_applies_to_the_tilt_keys(monkeypatch: pytest.MonkeyPatch) -> None:
    from mca_server import config_keys

    monkeypatch.setitem(config_keys.AXIS_DEFAULTS["surge"], "tilt_braking_time_s", 0.5)
    cfg = config.loads(DEFAULT)
    assert cfg.cueing["surge"].tilt_braking_time_s == 0.5
    assert cfg.cueing["sway"].tilt_braking_time_s == 1.0
    explicit = config.loads(DEFAULT + "\n[cueing.surge]\ntilt_braking_time_s = 1.0\n")
    assert explicit.cueing["surge"].tilt_braking_time_s == 1.0


def test_an_axis_may_sample_its_own_table() -> None:
    from mca_server.offline.problem import build_problem

    base = config.default()
    assert base.table_sampling("sway") == (0.1, 10, 2)
    own = config.loads(
        DEFAULT + "\n[cueing.sway]\nsample_time_s = 0.2\nhorizon = 15\ncontrol_horizon = 3\n"
    )
    assert own.table_sampling("sway") == (0.2, 15, 3)
    assert own.table_sampling("surge") == (0.1, 10, 2)  # the other axes keep [mpc]
    p = build_problem(own, "sway")
    assert (p.sample_time_s, p.horizon, p.control_horizon) == (0.2, 15, 3)
    assert p.H.shape == (6, 6)  # Nc = 3 moves of 2 inputs
    assert build_problem(own, "surge").H.shape == (4, 4)
    assert own.hash != base.hash
    # the [mpc] values themselves are the same table, and the same hash as before
    same = config.loads(DEFAULT + "\n[cueing.sway]\nhorizon = 10\n")
    assert same.table_sampling("sway") == (0.1, 10, 2) and same.hash == base.hash
    assert error_of("[cueing.sway]\ncontrol_horizon = 11\n").endswith(
        "'cueing.sway': control_horizon 11 must be <= horizon 10 (an axis without its own "
        "takes the [mpc] value)"
    )
    assert "'cueing.sway.horizon' = 0 is out of range [1, 60]" in error_of(
        "[cueing.sway]\nhorizon = 0\n"
    )
