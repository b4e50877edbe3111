"""Configuration: TOML in, a validated, frozen, fully resolved ``Config`` out.

Every key, its unit, default and allowed range is declared once in ``mca_server.config_keys`` and
documented in ``docs/config.md``. Files use SI units with angles in degrees; the loaded
``Config`` holds SI with angles in radians. Unknown keys and out-of-range values raise
``ConfigError`` naming the key, the value and the allowed range.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from mca_server import config_keys as keys
from mca_server.config_keys import BRAKING_LAWS as BRAKING_LAWS
from mca_server.config_keys import CUEING_AXES as CUEING_AXES
from mca_server.config_keys import MODELS as MODELS
from mca_server.config_keys import ROTATION_AXES as ROTATION_AXES
from mca_server.config_keys import TILT_OF_AXIS as TILT_OF_AXIS
from mca_server.config_keys import TRANSLATION_AXES as TRANSLATION_AXES
from mca_server.config_keys import Key as Key
from mca_server.config_read import check_keys as _check_keys
from mca_server.config_read import section as _section
from mca_server.config_read import value as _value
from mca_server.errors import ConfigError
from mca_server.files import TEXT_LIMIT_BYTES, decode_text, read_input


@dataclass(frozen=True)
class TranslationLimits:
    """Limits of one linear platform axis (SI)."""

    position_m: float
    velocity_m_s: float
    acceleration_m_s2: float


@dataclass(frozen=True)
class RotationLimits:
    """Limits of one rotational platform axis (radians)."""

    angle_rad: float
    rate_rad_s: float
    acceleration_rad_s2: float


@dataclass(frozen=True)
class Weights:
    """Cost weights of eq. (16); dimensionless multipliers of squared SI quantities."""

    specific_force: float
    position: float
    velocity: float
    tilt: float
    tilt_rate: float
    lin_acc: float
    tilt_acc: float


@dataclass(frozen=True)
class AxisCueing:
    """How one cueing axis (surge, sway, heave, yaw) is cued.

    For ``yaw`` the "linear" DOF is the yaw rotation: ``reference_limit`` is in rad/s,
    ``braking_decel`` in rad/s^2 and the tracked output is the yaw rate.
    """

    name: str
    model: str
    tilt: str | None  # "pitch" / "roll" for 2-DOF axes
    braking_time_s: float
    reference_limit: float
    braking_decel: float
    velocity_time_constant_s: float
    tilt_braking_time_s: float
    tilt_braking_decel_rad_s2: float
    tilt_rate_time_constant_s: float
    weights: Weights
    #: The table's reference predictor: r_k = r_0 * reference_decay^k (1: constant) ...
    reference_decay: float = 1.0
    #: ... + τ (1 − e^(−k dt/τ)) r'_0 with τ = reference_trend_s (0: no trend parameter).
    reference_trend_s: float = 0.0
    #: Parameter box of r'_0 (m/s³; yaw: rad/s²).
    reference_rate_limit: float = 30.0
    #: Online: time constant of the first-order filter that estimates r'_0 (s).
    reference_rate_filter_s: float = 0.05
    #: Online: the cue guard's margin (m/s²): the MPC's cue stays between 0 and the
    #: reference, widened by this (surge, sway, heave).
    cue_margin: float = 0.15
    #: The axis's own mp-QP sampling (0: ``mpc.sample_time_s`` / ``horizon`` /
    #: ``control_horizon``); ``Config.table_sampling`` resolves it.
    sample_time_s: float = 0.0
    horizon: int = 0
    control_horizon: int = 0


@dataclass(frozen=True)
class Washout:
    """Classical washout of the seed's Table 1 for one axis."""

    gain: float
    hp_omega_rad_s: float
    hp_zeta: float
    washout_omega_rad_s: float
    tilt_gain: float
    tilt_omega_rad_s: float
    tilt_zeta: float
    rate_omega_rad_s: float


@dataclass(frozen=True)
class Mpc:
    """Settings shared by every MPC axis."""

    sample_time_s: float
    horizon: int
    control_horizon: int
    c_v: float
    c_u: float
    gravity_m_s2: float


@dataclass(frozen=True)
class Supervisor:
    stale_timeout_s: float
    engage_time_s: float
    park_time_s: float
    max_specific_force_m_s2: float
    max_angular_rate_rad_s: float


@dataclass(frozen=True)
class Engine:
    tick_rate_hz: float
    spin_us: float
    realtime_priority: int
    phase_lock: int
    phase_target_us: float
    input_wait_us: float
    early_start_us: float


@dataclass(frozen=True)
class Service:
    prefix: str
    rig: str
    zenoh_config: str
    status_rate_hz: float
    rest_command_rate_hz: float
    log_dir: str
    flush_interval_s: float


@dataclass(frozen=True)
class Hexapod:
    """A hexapod platform (docs/hexapod.md): joints (m), neutral height, strokes, rails."""

    base_joints: tuple[tuple[float, float, float], ...]
    platform_joints: tuple[tuple[float, float, float], ...]
    neutral_height_m: float
    length_min_m: float
    length_max_m: float
    velocity_m_s: float
    rails_x: bool
    rails_y: bool


@dataclass(frozen=True)
class Config:
    """A fully resolved configuration. ``hash`` identifies it (SHA-256 hex)."""

    translation: Mapping[str, TranslationLimits]
    rotation: Mapping[str, RotationLimits]
    mpc: Mpc
    braking_law: str
    cueing: Mapping[str, AxisCueing]
    washout: Mapping[str, Washout]
    supervisor: Supervisor
    engine: Engine
    service: Service
    hexapod: Hexapod | None = None
    source: str = field(default="<defaults>", compare=False)
    base_dir: str = field(default=".", compare=False)

    def to_dict(self) -> dict[str, Any]:
        """The resolved config as plain JSON-compatible data (SI, radians)."""
        data: dict[str, Any] = _asdict(self)
        if data["hexapod"] is None:  # per-DOF platforms keep their hash
            del data["hexapod"]
        for cue in data["cueing"].values():
            if cue["reference_decay"] == 1.0:  # the seed's constant reference keeps its hash
                del cue["reference_decay"]
            if cue["reference_trend_s"] == 0.0:  # without a trend parameter, as before
                del cue["reference_trend_s"], cue["reference_rate_limit"]
                del cue["reference_rate_filter_s"]
            for k in keys.CUEING_TABLE:  # the [mpc] sampling keeps its hash
                if cue[k] in (0, data["mpc"][k]):
                    del cue[k]
        return data

    def table_sampling(self, axis: str) -> tuple[float, int, int]:
        """``(sample_time_s, horizon, control_horizon)`` of ``axis``'s mp-QP."""
        cue, mpc = self.cueing[axis], self.mpc
        return (
            cue.sample_time_s or mpc.sample_time_s,
            cue.horizon or mpc.horizon,
            cue.control_horizon or mpc.control_horizon,
        )

    @property
    def hash(self) -> str:
        blob = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()

    def limits_of(self, axis: str) -> TranslationLimits | RotationLimits:
        """Limits of a platform axis by name (surge, sway, heave, roll, pitch, yaw)."""
        if axis in self.translation:
            return self.translation[axis]
        return self.rotation[axis]


def _asdict(obj: Any) -> Any:
    if hasattr(obj, "__dataclass_fields__"):
        return {
            k: _asdict(getattr(obj, k)) for k, f in obj.__dataclass_fields__.items() if f.compare
        }
    if isinstance(obj, Mapping):
        return {k: _asdict(v) for k, v in obj.items()}
    if isinstance(obj, tuple):  # the hexapod's joints: JSON arrays, as a table stores them
        return [_asdict(v) for v in obj]
    return obj


def from_dict(data: Mapping[str, Any], source: str = "<dict>", base_dir: str = ".") -> Config:
    """Validate a parsed TOML document and resolve every default."""
    top = {"platform", "mpc", "braking", "cueing", "washout", "supervisor", "engine", "service"}
    _check_keys(data, top, "<top>")

    platform = _section(data, "platform", "platform")
    _check_keys(platform, {*TRANSLATION_AXES, *ROTATION_AXES, "hexapod", "rails"}, "platform")
    hexapod = _hexapod(platform)
    translation = {}
    for axis in TRANSLATION_AXES:
        sec = _section(platform, axis, f"platform.{axis}")
        _check_keys(sec, set(keys.TRANSLATION_LIMITS), f"platform.{axis}")
        v = {
            k: _value(sec, k, key, f"platform.{axis}") for k, key in keys.TRANSLATION_LIMITS.items()
        }
        translation[axis] = TranslationLimits(v["position"], v["velocity"], v["acceleration"])
    rotation = {}
    for axis in ROTATION_AXES:
        sec = _section(platform, axis, f"platform.{axis}")
        _check_keys(sec, set(keys.ROTATION_LIMITS), f"platform.{axis}")
        v = {k: _value(sec, k, key, f"platform.{axis}") for k, key in keys.ROTATION_LIMITS.items()}
        rotation[axis] = RotationLimits(v["angle"], v["rate"], v["acceleration"])

    sec = _section(data, "mpc", "mpc")
    _check_keys(sec, set(keys.MPC), "mpc")
    mpc = Mpc(**{k: _value(sec, k, key, "mpc") for k, key in keys.MPC.items()})
    if mpc.control_horizon > mpc.horizon:
        raise ConfigError(
            f"'mpc.control_horizon' = {mpc.control_horizon} must be <= 'mpc.horizon' = "
            f"{mpc.horizon}"
        )

    sec = _section(data, "braking", "braking")
    _check_keys(sec, {"law"}, "braking")
    braking_law = _value(sec, "law", Key("table2", choices=BRAKING_LAWS), "braking")

    cue_sec = _section(data, "cueing", "cueing")
    _check_keys(cue_sec, set(CUEING_AXES), "cueing")
    cueing = {
        axis: _axis_cueing(axis, _section(cue_sec, axis, f"cueing.{axis}")) for axis in CUEING_AXES
    }

    wo_sec = _section(data, "washout", "washout")
    _check_keys(wo_sec, set(CUEING_AXES), "washout")
    washout = {}
    for axis in CUEING_AXES:
        where = f"washout.{axis}"
        sec = _section(wo_sec, axis, where)
        _check_keys(sec, set(keys.WASHOUT), where)
        d = keys.WASHOUT_AXIS_DEFAULTS.get(axis, {})
        washout[axis] = Washout(
            **{k: _value(sec, k, key, where, d.get(k)) for k, key in keys.WASHOUT.items()}
        )

    sec = _section(data, "supervisor", "supervisor")
    _check_keys(sec, set(keys.SUPERVISOR), "supervisor")
    supervisor = Supervisor(
        **{k: _value(sec, k, key, "supervisor") for k, key in keys.SUPERVISOR.items()}
    )
    sec = _section(data, "engine", "engine")
    _check_keys(sec, set(keys.ENGINE), "engine")
    engine = Engine(**{k: _value(sec, k, key, "engine") for k, key in keys.ENGINE.items()})
    sec = _section(data, "service", "service")
    _check_keys(sec, set(keys.SERVICE), "service")
    service = Service(**{k: _value(sec, k, key, "service") for k, key in keys.SERVICE.items()})
    for name in ("prefix", "rig"):
        problem = keys.key_chunk_problem(getattr(service, name))
        if problem:
            raise ConfigError(
                f"'service.{name}' = {getattr(service, name)!r} {problem}; it must be one zenoh "
                "key chunk: non-empty, without '/', '*', '$', '?', '#' or white space"
            )

    cfg = Config(
        translation,
        rotation,
        mpc,
        braking_law,
        cueing,
        washout,
        supervisor,
        engine,
        service,
        hexapod,
        source=source,
        base_dir=base_dir,
    )
    for axis in CUEING_AXES:
        _, n, n_c = cfg.table_sampling(axis)
        if n_c > n:
            raise ConfigError(
                f"'cueing.{axis}': control_horizon {n_c} must be <= horizon {n} (an axis without "
                "its own takes the [mpc] value)"
            )
    return cfg


def _joints(sec: Mapping[str, Any], name: str) -> tuple[tuple[float, float, float], ...]:
    full, key = f"platform.hexapod.{name}", keys.HEXAPOD[name]
    raw = sec.get(name)
    if not isinstance(raw, list) or len(raw) != 6:
        raise ConfigError(f"'{full}' must be 6 points [x, y, z] (m), got {raw!r}")
    for i, p in enumerate(raw):
        ok = isinstance(p, list) and len(p) == 3
        ok = ok and all(isinstance(c, int | float) and not isinstance(c, bool) for c in p)
        if not ok or not all(math.isfinite(c) and key.lo <= c <= key.hi for c in p):
            raise ConfigError(
                f"'{full}[{i}]' = {p!r} must be a point [x, y, z] of numbers in "
                f"[{key.lo}, {key.hi}] m"
            )
    return tuple((float(p[0]), float(p[1]), float(p[2])) for p in raw)


def _hexapod(platform: Mapping[str, Any]) -> Hexapod | None:
    sec = _section(platform, "hexapod", "platform.hexapod")
    rails = _section(platform, "rails", "platform.rails")
    _check_keys(rails, set(keys.RAILS), "platform.rails")
    on = {}
    for name in keys.RAILS:
        raw = rails.get(name, False)
        if not isinstance(raw, bool):
            raise ConfigError(f"'platform.rails.{name}' = {raw!r} must be true or false")
        on[name] = raw
    if not sec:
        if any(on.values()):
            raise ConfigError("'platform.rails' carries a hexapod: it needs [platform.hexapod]")
        return None
    _check_keys(sec, set(keys.HEXAPOD), "platform.hexapod")
    scalars = ("neutral_height_m", "length_min_m", "length_max_m", "velocity_m_s")
    v = {k: _value(sec, k, keys.HEXAPOD[k], "platform.hexapod") for k in scalars}
    if v["length_min_m"] >= v["length_max_m"]:
        raise ConfigError(
            f"'platform.hexapod.length_min_m' = {v['length_min_m']} must be < "
            f"'platform.hexapod.length_max_m' = {v['length_max_m']}"
        )
    return Hexapod(
        _joints(sec, "base_joints"),
        _joints(sec, "platform_joints"),
        **v,
        rails_x=on["x"],
        rails_y=on["y"],
    )


def _axis_cueing(axis: str, sec: Mapping[str, Any]) -> AxisCueing:
    where = f"cueing.{axis}"
    tilt_keys = set(keys.CUEING_TILT) if axis in TILT_OF_AXIS else set()
    allowed = set(keys.CUEING_COMMON) | set(keys.CUEING_TABLE) | tilt_keys | {"weights"}
    _check_keys(sec, allowed, where)
    d = keys.AXIS_DEFAULTS[axis]
    v = {k: _value(sec, k, key, where, d.get(k)) for k, key in keys.CUEING_COMMON.items()}
    if axis not in TILT_OF_AXIS and v["model"] == "2dof":
        raise ConfigError(f"'{where}.model' = '2dof' needs a tilt axis; {axis} has none")
    if axis == "yaw":
        v["reference_limit"] = math.radians(v["reference_limit"])
        v["braking_decel"] = math.radians(v["braking_decel"])
        v["reference_rate_limit"] = math.radians(v["reference_rate_limit"])
    t = {k: _value(sec, k, key, where, d.get(k)) for k, key in keys.CUEING_TILT.items()}
    own = {
        k: _value(sec, k, key, where, d.get(k))
        for k, key in keys.CUEING_TABLE.items()
        if k in sec or k in d
    }
    w_sec = _section(sec, "weights", f"{where}.weights")
    _check_keys(w_sec, set(keys.WEIGHTS), f"{where}.weights")
    wd = keys.AXIS_WEIGHT_DEFAULTS.get(axis, {})
    weights = Weights(
        **{
            k: _value(w_sec, k, key, f"{where}.weights", wd.get(k))
            for k, key in keys.WEIGHTS.items()
        }
    )
    return AxisCueing(
        name=axis,
        model=v["model"],
        tilt=TILT_OF_AXIS.get(axis) if v["model"] == "2dof" else None,
        braking_time_s=v["braking_time_s"],
        reference_limit=v["reference_limit"],
        braking_decel=v["braking_decel"],
        velocity_time_constant_s=v["velocity_time_constant_s"],
        tilt_braking_time_s=t["tilt_braking_time_s"],
        tilt_braking_decel_rad_s2=t["tilt_braking_decel"],
        tilt_rate_time_constant_s=t["tilt_rate_time_constant_s"],
        weights=weights,
        reference_decay=v["reference_decay"],
        reference_trend_s=v["reference_trend_s"],
        reference_rate_limit=v["reference_rate_limit"],
        reference_rate_filter_s=v["reference_rate_filter_s"],
        cue_margin=v["cue_margin"],
        sample_time_s=own.get("sample_time_s", 0.0),
        horizon=own.get("horizon", 0),
        control_horizon=own.get("control_horizon", 0),
    )


def loads(text: str, source: str = "<string>", base_dir: str = ".") -> Config:
    """Parse and validate TOML text."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: invalid TOML: {exc}") from None
    try:
        return from_dict(data, source=source, base_dir=base_dir)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def load(path: str | Path) -> Config:
    """Load and validate a TOML config file."""
    p = Path(path)
    raw = read_input(p, "config", ConfigError, TEXT_LIMIT_BYTES)
    text = decode_text(raw, p, "config", ConfigError)
    return loads(text, source=str(p), base_dir=str(p.resolve().parent))


def default_text() -> str:
    """The TOML text of the default config shipped inside the package."""
    return resources.files("mca_server").joinpath("defaults/default.toml").read_text("utf-8")


def default() -> Config:
    """The default config (the seed's settings on a +-2.6 m rail simulator; horizon and
    reference predictor tuned over the drive library, docs/fidelity.md)."""
    return loads(default_text(), source="<default.toml>")


def resolve(config: Config | str | Path | None) -> Config:
    """A ``Config`` from a config, a path, or ``None`` (the default)."""
    if config is None:
        return default()
    if isinstance(config, Config):
        return config
    return load(config)


def schema() -> dict[str, dict[str, Key]]:
    """Every documented section and its keys (used by docs and tests)."""
    return keys.schema()
