"""Fuzzing of the config loader (``config.loads``): arbitrary TOML-ish text and mutated valid
configs load to a ``Config`` that keeps every declared range, or raise ``ConfigError``;
nothing else. Seeded; 100 examples per test in the suite, 20 000 with
``HYPOTHESIS_PROFILE=fuzz`` (``make fuzz``: 100 000 texts over the five tests)."""

from __future__ import annotations

import math
from dataclasses import astuple
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mca_server import config
from mca_server import config_keys as keys
from mca_server.errors import ConfigError

#: A warning (numpy, hypothesis) is a finding too: the user would see it.
pytestmark = pytest.mark.filterwarnings("error")

DEFAULT = config.default_text()
LINES = DEFAULT.splitlines()
VALUE_LINES = [i for i, line in enumerate(LINES) if "=" in line and not line.startswith("#")]


def within(value: Any, key: keys.Key, where: str, degrees: bool = False) -> None:
    assert isinstance(value, int if key.integer else float), where
    x = math.degrees(value) if degrees else value
    assert math.isfinite(x), where
    if key.lo is not None:
        assert x >= key.lo - 1e-9 * abs(key.lo), (where, value)
    if key.hi is not None:
        assert x <= key.hi + 1e-9 * abs(key.hi), (where, value)


def keeps_limits(cfg: config.Config) -> None:
    """Every numeric value of ``cfg`` inside its declared range, every cross-key rule kept."""
    for axis, lim in cfg.translation.items():
        for (name, key), v in zip(keys.TRANSLATION_LIMITS.items(), astuple(lim), strict=True):
            within(v, key, f"platform.{axis}.{name}")
    for axis, rot in cfg.rotation.items():
        for (name, key), v in zip(keys.ROTATION_LIMITS.items(), astuple(rot), strict=True):
            within(v, key, f"platform.{axis}.{name}", degrees=True)
    for group, table in (("mpc", keys.MPC), ("supervisor", keys.SUPERVISOR),
                         ("engine", keys.ENGINE)):  # fmt: skip
        for name, key in table.items():
            within(getattr(getattr(cfg, group), name), key, f"{group}.{name}")
    assert cfg.mpc.control_horizon <= cfg.mpc.horizon
    for name, key in keys.SERVICE.items():
        value = getattr(cfg.service, name)
        if isinstance(key.default, str):
            assert isinstance(value, str)
        else:
            within(value, key, f"service.{name}")
    assert keys.key_chunk_problem(cfg.service.prefix) is None
    assert keys.key_chunk_problem(cfg.service.rig) is None
    for axis, c in cfg.cueing.items():
        assert c.model in keys.MODELS
        for name in ("braking_time_s", "reference_limit", "braking_decel",
                     "velocity_time_constant_s", "reference_decay", "reference_trend_s",
                     "reference_rate_limit", "reference_rate_filter_s"):  # fmt: skip
            degrees = axis == "yaw" and name in (
                "reference_limit",
                "braking_decel",
                "reference_rate_limit",
            )
            within(getattr(c, name), keys.CUEING_COMMON[name], f"cueing.{axis}.{name}", degrees)
        within(c.tilt_braking_time_s, keys.CUEING_TILT["tilt_braking_time_s"], axis)
        within(c.tilt_braking_decel_rad_s2, keys.CUEING_TILT["tilt_braking_decel"], axis, True)
        within(c.tilt_rate_time_constant_s, keys.CUEING_TILT["tilt_rate_time_constant_s"], axis)
        for (name, key), v in zip(keys.WEIGHTS.items(), astuple(c.weights), strict=True):
            within(v, key, f"cueing.{axis}.weights.{name}")
    for axis, w in cfg.washout.items():
        for (name, key), v in zip(keys.WASHOUT.items(), astuple(w), strict=True):
            within(v, key, f"washout.{axis}.{name}")


def loads(text: str) -> None:
    try:
        cfg = config.loads(text, source="fuzz.toml")
    except ConfigError as exc:
        assert str(exc).startswith("fuzz.toml: ")
        return
    keeps_limits(cfg)


BOUNDS = sorted({b for table in config.schema().values() for k in table.values()
                 for b in (k.lo, k.hi) if b is not None})  # fmt: skip
near_bounds = st.tuples(st.sampled_from(BOUNDS), st.sampled_from([-1, 0, 0, 1])).map(
    lambda bd: repr(math.nextafter(float(bd[0]), bd[1] * math.inf) if bd[1] else bd[0])
)
toml_values = st.one_of(
    near_bounds,
    near_bounds,
    st.integers(-(2**70), 2**70).map(str),
    st.floats().map(lambda x: {"nan": "nan", "inf": "inf", "-inf": "-inf"}.get(str(x), repr(x))),
    st.sampled_from(["true", "false", '""', '"mca"', '"a/b"', "[1, 2]", "{ a = 1 }", "0x10",
                     "1979-05-27", "1e400", "-0.0", "+1.5", "'rig 2'", '"é😀"', "[]"]),
    st.text(max_size=12).map(lambda s: '"' + s.replace("\\", "").replace('"', "") + '"'),
)  # fmt: skip


PLATFORM = DEFAULT[: DEFAULT.index("[mpc]")]


@given(st.text(alphabet=st.sampled_from(list('[]=."#\n abcdeghilmnoprstuvwxyz_0123456789-+e')),
               max_size=200))  # fmt: skip
def test_toml_ish_text(text: str) -> None:
    loads(text)
    loads(PLATFORM + "\n" + text)


@given(st.lists(st.tuples(st.sampled_from(VALUE_LINES), toml_values), min_size=1, max_size=4))
def test_valid_config_with_values_replaced(changes: list[tuple[int, str]]) -> None:
    lines = list(LINES)
    for i, value in changes:
        lines[i] = lines[i].split("=", 1)[0] + "= " + value
    loads("\n".join(lines))


@given(st.lists(st.tuples(st.integers(0, len(DEFAULT)), st.integers(0, 3), st.text(max_size=3)),
                min_size=1, max_size=4))  # fmt: skip
def test_valid_config_with_characters_edited(edits: list[tuple[int, int, str]]) -> None:
    text = DEFAULT
    for at, cut, insert in edits:
        text = text[:at] + insert + text[at + cut :]
    loads(text)


SECTIONS = sorted({line for line in LINES if line.startswith("[")})
NAMES = sorted({n for table in config.schema().values() for n in table} | {"x", "weights"})
ANY_SECTION = st.sampled_from([*SECTIONS, "[cueing.heave.weights]", "[extra]"])


@given(st.lists(st.tuples(ANY_SECTION, st.sampled_from(NAMES), toml_values), min_size=1,
                max_size=3))  # fmt: skip
def test_keys_added_in_any_section(added: list[tuple[str, str, str]]) -> None:
    lines = list(LINES)
    for section, name, value in added:
        at = lines.index(section) + 1 if section in lines else len(lines)
        lines[at:at] = [f"{name} = {value}"] if at < len(lines) else [section, f"{name} = {value}"]
    loads("\n".join(lines))


@given(st.text(max_size=300))
def test_arbitrary_text(text: str) -> None:
    loads(text)
