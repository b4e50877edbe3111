"""Configuration: TOML in, a validated, frozen, fully resolved ``Config`` out.

Every key, its unit, default and allowed range is declared once in ``_SCHEMA`` below and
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

from mca_server.errors import ConfigError

TRANSLATION_AXES = ("surge", "sway", "heave")
ROTATION_AXES = ("roll", "pitch", "yaw")
CUEING_AXES = ("surge", "sway", "heave", "yaw")
# The tilt used by each 2-DOF axis for tilt coordination (seed II.E).
TILT_OF_AXIS = {"surge": "pitch", "sway": "roll"}
MODELS = ("2dof", "1dof", "washout", "off")
BRAKING_LAWS = ("table2", "eq14")


@dataclass(frozen=True)
class Key:
    """One scalar config key: default, inclusive range, unit and whether it is an angle."""

    default: Any
    lo: float | None = None
    hi: float | None = None
    unit: str = ""
    doc: str = ""
    degrees: bool = False  # given in degrees in the file, stored in radians
    choices: tuple[str, ...] = ()
    integer: bool = False


_TRANSLATION_LIMITS = {
    "position": Key(None, 1e-3, 100.0, "m", "|pos| <= position"),
    "velocity": Key(None, 1e-3, 100.0, "m/s", "|vel| <= velocity"),
    "acceleration": Key(None, 1e-3, 100.0, "m/s^2", "|acc| <= acceleration"),
}
_ROTATION_LIMITS = {
    "angle": Key(None, 0.01, 90.0, "deg", "|angle| <= angle", degrees=True),
    "rate": Key(None, 0.01, 360.0, "deg/s", "|rate| <= rate", degrees=True),
    "acceleration": Key(None, 0.01, 3600.0, "deg/s^2", "|ang. acc| <= acceleration", degrees=True),
}
_MPC = {
    "sample_time_s": Key(0.1, 1e-3, 1.0, "s", "MPC model sampling time (eq. 16 dt)"),
    "horizon": Key(5, 1, 60, "", "prediction horizon N", integer=True),
    "control_horizon": Key(2, 1, 60, "", "control horizon Nc (move blocking)", integer=True),
    "c_v": Key(1.0, 0.0, 10.0, "", "velocity factor of the braking condition, eq. (12)"),
    "c_u": Key(0.45, 0.0, 10.0, "", "acceleration factor of the braking condition, eq. (12)"),
    "gravity_m_s2": Key(9.80665, 9.0, 10.5, "m/s^2", "gravity used by tilt coordination"),
}
_CUEING_COMMON = {
    "model": Key("2dof", unit="", doc="2dof | 1dof | washout | off", choices=MODELS),
    "braking_time_s": Key(1.5, 0.05, 10.0, "s", "braking time T of eq. (12), linear DOF"),
    "reference_limit": Key(
        6.0, 0.01, 100.0, "m/s^2 (yaw: deg/s)", "parameter box of the reference"
    ),
    "braking_decel": Key(0.5, 0.01, 100.0, "m/s^2 (yaw: deg/s^2)", "u_thd of table 2 / eq. (14)"),
    "velocity_time_constant_s": Key(0.3, 0.01, 10.0, "s", "T_v of the velocity-limit law"),
}
_CUEING_TILT = {
    "tilt_braking_time_s": Key(1.0, 0.05, 10.0, "s", "braking time of the tilt condition"),
    "tilt_braking_decel": Key(
        11.0, 0.01, 3600.0, "deg/s^2", "u_thd of the tilt braking law", degrees=True
    ),
    "tilt_rate_time_constant_s": Key(0.2, 0.01, 10.0, "s", "T_v of the tilt-rate limit law"),
}
_WEIGHTS = {
    "specific_force": Key(1.0, 0.0, 1e6, "1/(m/s^2)^2", "tracking error weight Q_u (eq. 16)"),
    "position": Key(0.02, 0.0, 1e6, "1/m^2", "position weight Q_x (washout)"),
    "velocity": Key(0.05, 0.0, 1e6, "1/(m/s)^2", "velocity weight"),
    "tilt": Key(0.0, 0.0, 1e6, "1/rad^2", "tilt angle weight"),
    "tilt_rate": Key(0.5, 0.0, 1e6, "1/(rad/s)^2", "tilt rate weight"),
    "lin_acc": Key(1e-3, 1e-9, 1e6, "1/(m/s^2)^2", "linear acceleration input weight R"),
    "tilt_acc": Key(1e-2, 1e-9, 1e6, "1/(rad/s^2)^2", "tilt acceleration input weight R"),
}
_WASHOUT = {
    "gain": Key(0.6, 0.0, 10.0, "", "k of the Table 1 high-pass"),
    "hp_omega_rad_s": Key(2.5, 0.01, 100.0, "rad/s", "omega_n1 of the 2nd-order high-pass"),
    "hp_zeta": Key(1.0, 0.1, 10.0, "", "xi of the 2nd-order high-pass"),
    "washout_omega_rad_s": Key(0.3, 0.0, 100.0, "rad/s", "omega_w of the washout pole"),
    "tilt_gain": Key(1.0, 0.0, 10.0, "", "k of the tilt low-pass"),
    "tilt_omega_rad_s": Key(1.0, 0.01, 100.0, "rad/s", "omega_n2 of the tilt low-pass"),
    "tilt_zeta": Key(1.0, 0.1, 10.0, "", "xi of the tilt low-pass"),
    "rate_omega_rad_s": Key(0.2, 0.0, 100.0, "rad/s", "omega_b of the yaw-rate high-pass"),
}
_SUPERVISOR = {
    "stale_timeout_s": Key(0.05, 0.002, 10.0, "s", "input older than this -> soft stop"),
    "engage_time_s": Key(2.0, 0.05, 60.0, "s", "duration of the engage ramp"),
    "park_time_s": Key(4.0, 0.05, 120.0, "s", "upper bound on the parking manoeuvre"),
    "max_specific_force_m_s2": Key(30.0, 1.0, 1000.0, "m/s^2", "|input| above -> rejected"),
    "max_angular_rate_rad_s": Key(10.0, 0.1, 1000.0, "rad/s", "|input rate| above -> rejected"),
}
_ENGINE = {
    "tick_rate_hz": Key(1000.0, 10.0, 10000.0, "Hz", "online tick rate"),
    "spin_us": Key(100.0, 0.0, 5000.0, "us", "busy-wait before each deadline"),
    "realtime_priority": Key(0, 0, 99, "", "SCHED_FIFO priority, 0 = off", integer=True),
    "phase_lock": Key(1, 0, 1, "", "1 = lock the tick phase to the input arrivals", integer=True),
    "phase_target_us": Key(
        300.0, 10.0, 900.0, "us", "locked: inputs arrive this long before the tick starts"
    ),
    "input_wait_us": Key(
        300.0, 0.0, 900.0, "us", "a tick holds its start at most this long for a due, late input"
    ),
}
_SERVICE = {
    "prefix": Key("mca", doc="key expression prefix"),
    "rig": Key("rig1", doc="rig name, one key space per rig"),
    "zenoh_config": Key("", doc="path to a zenoh JSON5 config (relative to this file)"),
    "status_rate_hz": Key(20.0, 1.0, 100.0, "Hz", "status publication rate"),
    "log_dir": Key("logs", doc="directory of MCAP logs (relative to the working dir)"),
    "flush_interval_s": Key(0.05, 0.005, 1.0, "s", "MCAP flush period (crash loss bound)"),
}

# Per-axis defaults that differ from _CUEING_COMMON.
_AXIS_DEFAULTS: dict[str, dict[str, Any]] = {
    # braking_decel / T_v tuned with `mca tune` over the built-in drives (docs/fidelity.md).
    "surge": {"model": "2dof", "braking_decel": 5.0, "velocity_time_constant_s": 0.1},
    "sway": {"model": "2dof", "braking_decel": 5.0, "velocity_time_constant_s": 0.1},
    "heave": {"model": "1dof", "reference_limit": 4.0, "braking_time_s": 0.5, "braking_decel": 0.5},
    "yaw": {
        "model": "1dof",
        "reference_limit": 30.0,
        "braking_time_s": 1.0,
        "braking_decel": 5.0,
        "velocity_time_constant_s": 0.3,
    },
}
_AXIS_WEIGHT_DEFAULTS: dict[str, dict[str, Any]] = {
    "heave": {"position": 0.5, "velocity": 0.2},
    "yaw": {"position": 0.05, "velocity": 0.0},
}
_WASHOUT_AXIS_DEFAULTS: dict[str, dict[str, Any]] = {
    "heave": {"gain": 0.5, "hp_omega_rad_s": 4.0, "tilt_gain": 0.0},
    "yaw": {"gain": 0.6, "tilt_gain": 0.0},
}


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


@dataclass(frozen=True)
class Service:
    prefix: str
    rig: str
    zenoh_config: str
    status_rate_hz: float
    log_dir: str
    flush_interval_s: float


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
    source: str = field(default="<defaults>", compare=False)
    base_dir: str = field(default=".", compare=False)

    def to_dict(self) -> dict[str, Any]:
        """The resolved config as plain JSON-compatible data (SI, radians)."""
        data: dict[str, Any] = _asdict(self)
        return data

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
    return obj


def _check_keys(section: Mapping[str, Any], allowed: set[str], where: str) -> None:
    for k in section:
        if k not in allowed:
            raise ConfigError(f"unknown key '{where}.{k}' (allowed: {', '.join(sorted(allowed))})")


def _allowed(key: Key) -> str:
    """The allowed values of a key, for error messages: ``a number in [lo, hi] unit``."""
    if key.choices:
        return f"one of {', '.join(key.choices)}"
    if isinstance(key.default, str):
        return "a string"
    kind = "an integer" if key.integer else "a number"
    return f"{kind} in [{key.lo}, {key.hi}] {key.unit}".rstrip()


def _value(section: Mapping[str, Any], name: str, key: Key, where: str, default: Any = None) -> Any:
    full = f"{where}.{name}"
    raw = section.get(name, key.default if default is None else default)
    if raw is None:
        raise ConfigError(f"missing key '{full}' ({key.doc}; allowed: {_allowed(key)})")
    if key.choices or isinstance(key.default, str):
        if not isinstance(raw, str):
            raise ConfigError(f"'{full}' = {raw!r} must be {_allowed(key)}")
        if key.choices and raw not in key.choices:
            raise ConfigError(f"'{full}' = {raw!r} is not {_allowed(key)}")
        return raw
    if isinstance(raw, bool) or not isinstance(raw, int | float):
        raise ConfigError(f"'{full}' = {raw!r} must be {_allowed(key)}")
    if key.integer and not isinstance(raw, int):
        raise ConfigError(f"'{full}' = {raw!r} must be {_allowed(key)}")
    if not math.isfinite(raw):
        raise ConfigError(f"'{full}' = {raw!r} is not finite; allowed: {_allowed(key)}")
    if (key.lo is not None and raw < key.lo) or (key.hi is not None and raw > key.hi):
        raise ConfigError(
            f"'{full}' = {raw!r} is out of range [{key.lo}, {key.hi}] {key.unit}".rstrip()
        )
    if key.integer:
        return int(raw)
    value = float(raw)
    return math.radians(value) if key.degrees else value


def _section(data: Mapping[str, Any], name: str, where: str) -> Mapping[str, Any]:
    sec = data.get(name, {})
    if not isinstance(sec, Mapping):
        raise ConfigError(f"'{where}' must be a table, got {sec!r}")
    return sec


def from_dict(data: Mapping[str, Any], source: str = "<dict>", base_dir: str = ".") -> Config:
    """Validate a parsed TOML document and resolve every default."""
    top = {"platform", "mpc", "braking", "cueing", "washout", "supervisor", "engine", "service"}
    _check_keys(data, top, "<top>")

    platform = _section(data, "platform", "platform")
    _check_keys(platform, set(TRANSLATION_AXES + ROTATION_AXES), "platform")
    translation = {}
    for axis in TRANSLATION_AXES:
        sec = _section(platform, axis, f"platform.{axis}")
        _check_keys(sec, set(_TRANSLATION_LIMITS), f"platform.{axis}")
        v = {k: _value(sec, k, key, f"platform.{axis}") for k, key in _TRANSLATION_LIMITS.items()}
        translation[axis] = TranslationLimits(v["position"], v["velocity"], v["acceleration"])
    rotation = {}
    for axis in ROTATION_AXES:
        sec = _section(platform, axis, f"platform.{axis}")
        _check_keys(sec, set(_ROTATION_LIMITS), f"platform.{axis}")
        v = {k: _value(sec, k, key, f"platform.{axis}") for k, key in _ROTATION_LIMITS.items()}
        rotation[axis] = RotationLimits(v["angle"], v["rate"], v["acceleration"])

    sec = _section(data, "mpc", "mpc")
    _check_keys(sec, set(_MPC), "mpc")
    mpc = Mpc(**{k: _value(sec, k, key, "mpc") for k, key in _MPC.items()})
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
        _check_keys(sec, set(_WASHOUT), where)
        d = _WASHOUT_AXIS_DEFAULTS.get(axis, {})
        washout[axis] = Washout(
            **{k: _value(sec, k, key, where, d.get(k)) for k, key in _WASHOUT.items()}
        )

    sec = _section(data, "supervisor", "supervisor")
    _check_keys(sec, set(_SUPERVISOR), "supervisor")
    supervisor = Supervisor(
        **{k: _value(sec, k, key, "supervisor") for k, key in _SUPERVISOR.items()}
    )
    sec = _section(data, "engine", "engine")
    _check_keys(sec, set(_ENGINE), "engine")
    engine = Engine(**{k: _value(sec, k, key, "engine") for k, key in _ENGINE.items()})
    sec = _section(data, "service", "service")
    _check_keys(sec, set(_SERVICE), "service")
    service = Service(**{k: _value(sec, k, key, "service") for k, key in _SERVICE.items()})
    if (
        not service.prefix
        or not service.rig
        or any(c in s for s in (service.prefix, service.rig) for c in "*$?# ")
    ):
        raise ConfigError(
            f"'service.prefix' = {service.prefix!r} / 'service.rig' = {service.rig!r} must be "
            "non-empty key-expression chunks without wildcards or spaces"
        )

    return Config(
        translation,
        rotation,
        mpc,
        braking_law,
        cueing,
        washout,
        supervisor,
        engine,
        service,
        source=source,
        base_dir=base_dir,
    )


def _axis_cueing(axis: str, sec: Mapping[str, Any]) -> AxisCueing:
    where = f"cueing.{axis}"
    tilt_keys = set(_CUEING_TILT) if axis in TILT_OF_AXIS else set()
    _check_keys(sec, set(_CUEING_COMMON) | tilt_keys | {"weights"}, where)
    d = _AXIS_DEFAULTS[axis]
    v = {k: _value(sec, k, key, where, d.get(k)) for k, key in _CUEING_COMMON.items()}
    if axis not in TILT_OF_AXIS and v["model"] == "2dof":
        raise ConfigError(f"'{where}.model' = '2dof' needs a tilt axis; {axis} has none")
    if axis == "yaw":
        v["reference_limit"] = math.radians(v["reference_limit"])
        v["braking_decel"] = math.radians(v["braking_decel"])
    t = {k: _value(sec, k, key, where) for k, key in _CUEING_TILT.items()}
    w_sec = _section(sec, "weights", f"{where}.weights")
    _check_keys(w_sec, set(_WEIGHTS), f"{where}.weights")
    wd = _AXIS_WEIGHT_DEFAULTS.get(axis, {})
    weights = Weights(
        **{k: _value(w_sec, k, key, f"{where}.weights", wd.get(k)) for k, key in _WEIGHTS.items()}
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
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read config '{p}': {exc.strerror}") from None
    return loads(text, source=str(p), base_dir=str(p.resolve().parent))


def default_text() -> str:
    """The TOML text of the default config shipped inside the package."""
    return resources.files("mca_server").joinpath("defaults/default.toml").read_text("utf-8")


def default() -> Config:
    """The default config (the seed's settings on a +-2.6 m rail simulator)."""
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
    return {
        "platform.<surge|sway|heave>": _TRANSLATION_LIMITS,
        "platform.<roll|pitch|yaw>": _ROTATION_LIMITS,
        "mpc": _MPC,
        "braking": {"law": Key("table2", doc="table2 | eq14", choices=BRAKING_LAWS)},
        "cueing.<axis>": {**_CUEING_COMMON, **_CUEING_TILT},
        "cueing.<axis>.weights": _WEIGHTS,
        "washout.<axis>": _WASHOUT,
        "supervisor": _SUPERVISOR,
        "engine": _ENGINE,
        "service": _SERVICE,
    }
