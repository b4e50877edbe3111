"""Hexapod platforms: the config contract, `mca workspace`, the refusal of `mca build`, the
offline cue columns, and the derived limits against seeded random poses and rates."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from mca_server import cli, config
from mca_server.errors import ConfigError
from mca_server.kinematics import hexapod
from mca_server.kinematics.limits_toml import limits_table, with_limits

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
EXAMPLE_FILES = ("hexapod.toml", "hexapod-rails.toml")


def example(name: str) -> config.Config:
    return config.load(EXAMPLES / name)


def edited(name: str, old: str, new: str) -> str:
    text = (EXAMPLES / name).read_text()
    assert old in text
    return text.replace(old, new, 1)


def test_a_config_without_a_hexapod_keeps_its_hash_and_dict() -> None:
    cfg = config.default()
    assert cfg.hexapod is None and "hexapod" not in cfg.to_dict()
    assert hexapod.build(cfg) is None
    hexapod.check(cfg)  # nothing to prove


def test_the_examples_load_with_their_geometry() -> None:
    alone, rails = example("hexapod.toml"), example("hexapod-rails.toml")
    assert alone.hexapod is not None and rails.hexapod is not None
    assert (alone.hexapod.rails_x, rails.hexapod.rails_x, rails.hexapod.rails_y) == (
        False,
        True,
        True,
    )
    assert (
        len(alone.hexapod.base_joints) == 6 and alone.to_dict()["hexapod"]["length_max_m"] == 1.65
    )
    assert alone.hash != rails.hash


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("length_min_m = 1.0 ", "length_min_m = 1.7 ", "length_min_m' = 1.7 must be <"),
        ("velocity_m_s = 0.6", "velocity_m_s = -1.0", "'platform.hexapod.velocity_m_s' = -1.0"),
        ("base_joints = [\n", "base_joints = [\n    [0.0, 0.0, 0.0],\n", "6 points"),
        (
            "[platform.hexapod]",
            "[platform.hexapod]\nstroke = 2",
            "unknown key 'platform.hexapod.stroke'",
        ),
    ],
)
def test_bad_hexapod_keys_are_named(old: str, new: str, message: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(message)):
        config.loads(edited("hexapod.toml", old, new))


def test_rails_need_a_hexapod_and_booleans() -> None:
    with pytest.raises(ConfigError, match=re.escape("needs [platform.hexapod]")):
        config.loads(config.default_text() + "\n[platform.rails]\nx = true\n")
    with pytest.raises(
        ConfigError, match=re.escape("'platform.rails.y' = 1 must be true or false")
    ):
        config.loads(edited("hexapod-rails.toml", "y = true", "y = 1"))


def test_a_point_with_a_bad_coordinate_is_named() -> None:
    with pytest.raises(ConfigError, match=r"'platform.hexapod.platform_joints\[2\]' = \[99.0"):
        config.loads(_with_platform_joint(2, "[99.0, 0.0, 0.0]"))
    with pytest.raises(ConfigError, match=r"platform_joints\[0\]' = \[0.1, 0.2\]"):
        config.loads(_with_platform_joint(0, "[0.1, 0.2]"))


def _with_platform_joint(i: int, point: str) -> str:
    text = (EXAMPLES / "hexapod.toml").read_text()
    head, rest = text.split("platform_joints = [\n", 1)
    lines = rest.split("\n")
    lines[i] = f"    {point},"
    return head + "platform_joints = [\n" + "\n".join(lines)


@pytest.mark.parametrize("name", EXAMPLE_FILES)
def test_workspace_json_matches_the_example_and_a_million_samples_keep_the_limits(
    name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["workspace", str(EXAMPLES / name), "--json"]) == 0
    limits = json.loads(capsys.readouterr().out)
    cfg = example(name)
    # The example carries exactly the limits derived from its geometry.
    for axis, keys in limits.items():
        for key, value in keys.items():
            assert config.loads((EXAMPLES / name).read_text()) == cfg
            stored = cfg.limits_of(axis)
            unit_value = {
                "position": getattr(stored, "position_m", None),
                "velocity": getattr(stored, "velocity_m_s", None),
                "angle": getattr(stored, "angle_rad", None),
                "rate": getattr(stored, "rate_rad_s", None),
            }[key]
            assert unit_value is not None
            expect = math.radians(value) if key in ("angle", "rate") else value
            assert unit_value == pytest.approx(expect, rel=2e-3), (axis, key)
    h = cfg.hexapod
    assert h is not None
    core = hexapod.build(cfg)
    assert core is not None
    pose_half, rate_half = hexapod.config_box(cfg)
    rng = np.random.default_rng(16)
    worst = (np.inf, 0.0, 0.0)
    for _ in range(10):  # 10 x 100 000 poses and rates
        n = 100_000
        q = rng.uniform(-1.0, 1.0, (n, 6))
        v = rng.uniform(-1.0, 1.0, (n, 6))
        # One coordinate in 8 pinned to a face of the box, where the limits bind.
        q = np.where(rng.random((n, 6)) < 0.125, np.sign(q), q) * np.array(pose_half)
        v = np.where(rng.random((n, 6)) < 0.125, np.sign(v), v) * np.array(rate_half)
        lengths, rates = core.actuators(np.ascontiguousarray(q), np.ascontiguousarray(v))
        worst = (
            min(worst[0], float(lengths.min())),
            max(worst[1], float(lengths.max())),
            max(worst[2], float(np.abs(rates).max())),
        )
    assert worst[0] >= h.length_min_m and worst[1] <= h.length_max_m, worst
    assert worst[2] <= h.velocity_m_s, worst
    # ... and the box is not needlessly small: the samples use most of the stroke or speed.
    assert worst[1] > h.length_max_m - 0.05 or worst[0] < h.length_min_m + 0.05, worst


def test_workspace_o_writes_a_config_that_builds(tmp_path: Path) -> None:
    src = tmp_path / "big.toml"
    src.write_text(
        edited("hexapod.toml", "position = 0.1265       # m", "position = 0.4       # m")
    )
    out = tmp_path / "fit.toml"
    assert cli.main(["workspace", str(src), "-o", str(out)]) == 0
    fitted = config.load(out)
    hexapod.check(fitted)  # proven
    assert fitted.translation["surge"].position_m < 0.4
    assert "# A typical 6-DOF driving hexapod" in out.read_text()  # comments kept


def test_build_refuses_a_box_past_the_strokes_naming_actuator_and_pose(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "big.toml"
    src.write_text(edited("hexapod.toml", "position = 0.0911", "position = 0.3"))
    assert cli.main(["build", str(src), "-o", str(tmp_path / "t.mcat")]) == 2
    err = capsys.readouterr().err
    assert "leaves its limits: actuator" in err and "z=" in err and "roll=" in err, err
    assert not (tmp_path / "t.mcat").exists()


def test_with_limits_replaces_and_adds_keys() -> None:
    text = "[platform.surge]\nposition = 1.0  # m\n\n[platform.roll]\nangle = 3.0\n"
    limits = limits_table(
        (0.5, 0, 0, math.radians(2.0), 0, 0), (0.7, 0, 0, math.radians(4.0), 0, 0)
    )
    out = with_limits(text, {"surge": limits["surge"], "roll": limits["roll"]})
    assert "position = 0.5  # m" in out and "velocity = 0.7" in out
    assert "angle = 2.0" in out and "rate = 4.0" in out


def test_the_report_summary_measures_the_stroke_used() -> None:
    from mca_server.fidelity import actuators_plot

    cfg = example("hexapod.toml")
    h = cfg.hexapod
    assert h is not None
    commands = np.zeros((3, 19))
    at_rest = actuators_plot.summary(cfg, commands)
    assert at_rest["stroke_used"] == 0.0 and at_rest["speed_used"] == 0.0
    neutral = at_rest["length_max_m"]
    commands[1, 3] = 0.5 * (h.length_max_m - neutral)  # heave half way up the stroke
    commands[2, 9] = 0.3  # vz
    s = actuators_plot.summary(cfg, commands)
    # a heave moves each actuator by about dz * (its z direction cosine, h / l at neutral)
    cos_z = h.neutral_height_m / neutral
    assert s["stroke_used"] == pytest.approx(0.5 * cos_z, rel=0.05) and s["length_max_m"] > neutral
    assert s["rate_max_m_s"] == pytest.approx(0.3 * cos_z, rel=1e-5)  # joints rounded to 1 um
    assert s["speed_used"] == pytest.approx(s["rate_max_m_s"] / h.velocity_m_s)
