"""Every config key, declared once: its default, inclusive range, unit and documentation.

``mca_server.config`` loads and checks files against these tables; ``docs/config.md`` is
generated from them (``tools/gen_config_docs.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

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
    inherits: str = ""  # absent: the value of this other key (default None)


TRANSLATION_LIMITS = {
    "position": Key(None, 1e-3, 100.0, "m", "|pos| <= position"),
    "velocity": Key(None, 1e-3, 100.0, "m/s", "|vel| <= velocity"),
    "acceleration": Key(None, 1e-3, 100.0, "m/s^2", "|acc| <= acceleration"),
}
ROTATION_LIMITS = {
    "angle": Key(None, 0.01, 90.0, "deg", "|angle| <= angle", degrees=True),
    "rate": Key(None, 0.01, 360.0, "deg/s", "|rate| <= rate", degrees=True),
    "acceleration": Key(None, 0.01, 3600.0, "deg/s^2", "|ang. acc| <= acceleration", degrees=True),
}
MPC = {
    "sample_time_s": Key(0.1, 1e-3, 1.0, "s", "MPC model sampling time (eq. 16 dt)"),
    "horizon": Key(10, 1, 60, "", "prediction horizon N", integer=True),
    "control_horizon": Key(2, 1, 60, "", "control horizon Nc (move blocking)", integer=True),
    "c_v": Key(1.0, 0.01, 10.0, "", "velocity factor of the braking condition, eq. (12)"),
    "c_u": Key(0.45, 0.01, 10.0, "", "acceleration factor of the braking condition, eq. (12)"),
    "gravity_m_s2": Key(9.80665, 9.0, 10.5, "m/s^2", "gravity used by tilt coordination"),
}
CUEING_COMMON = {
    "model": Key("2dof", unit="", doc="2dof | 1dof | washout | off", choices=MODELS),
    "braking_time_s": Key(1.5, 0.05, 10.0, "s", "braking time T of eq. (12), linear DOF"),
    "reference_limit": Key(
        6.0, 0.01, 100.0, "m/s^2 (yaw: deg/s)", "parameter box of the reference"
    ),
    "braking_decel": Key(0.5, 0.01, 100.0, "m/s^2 (yaw: deg/s^2)", "u_thd of table 2 / eq. (14)"),
    "velocity_time_constant_s": Key(0.3, 0.01, 10.0, "s", "T_v of the velocity-limit law"),
    "reference_decay": Key(
        1.0,
        0.0,
        1.0,
        "",
        "reference predictor of the table: r_k = r_0 * decay^k over the horizon (1: the "
        "seed's constant reference)",
    ),
    "reference_trend_s": Key(
        0.0,
        0.0,
        10.0,
        "s",
        "trend of the reference predictor: r_k = r_0 * decay^k + tau * (1 - exp(-k dt / tau)) "
        "* r'_0, r'_0 the reference's filtered rate of change, an extra table parameter (0: off)",
    ),
    "reference_rate_limit": Key(
        30.0, 0.01, 1000.0, "m/s^3 (yaw: deg/s^2)", "parameter box of the reference's rate"
    ),
    "reference_rate_filter_s": Key(
        0.05, 0.001, 1.0, "s", "online: time constant of the first-order filter of r'_0"
    ),
    # the seed's Table 3 perception threshold of specific force (docs/saturation.md §1)
    "cue_margin": Key(
        0.15,
        0.0,
        100.0,
        "m/s^2",
        "online cue guard of an MPC axis: its cue is kept between 0 and the reference, "
        "widened by this margin, before the saturation logic (surge, sway, heave; not used on "
        "yaw; 100: off)",
    ),
}
#: An axis's own mp-QP sampling, for its table only (absent: the ``[mpc]`` value).
CUEING_TABLE = {
    "sample_time_s": Key(
        None,
        1e-3,
        1.0,
        "s",
        "MPC model sampling time of this axis's table",
        inherits="mpc.sample_time_s",
    ),
    "horizon": Key(
        None,
        1,
        60,
        "",
        "prediction horizon N of this axis's table",
        integer=True,
        inherits="mpc.horizon",
    ),
    "control_horizon": Key(
        None,
        1,
        60,
        "",
        "control horizon Nc (move blocking) of this axis's table",
        integer=True,
        inherits="mpc.control_horizon",
    ),
}
CUEING_TILT = {
    "tilt_braking_time_s": Key(1.0, 0.05, 10.0, "s", "braking time of the tilt condition"),
    "tilt_braking_decel": Key(
        11.0, 0.01, 3600.0, "deg/s^2", "u_thd of the tilt braking law", degrees=True
    ),
    "tilt_rate_time_constant_s": Key(0.2, 0.01, 10.0, "s", "T_v of the tilt-rate limit law"),
}
WEIGHTS = {
    "specific_force": Key(1.0, 0.0, 1e6, "1/(m/s^2)^2", "tracking error weight Q_u (eq. 16)"),
    "position": Key(0.02, 0.0, 1e6, "1/m^2", "position weight Q_x (washout)"),
    "velocity": Key(0.05, 0.0, 1e6, "1/(m/s)^2", "velocity weight"),
    "tilt": Key(0.0, 0.0, 1e6, "1/rad^2", "tilt angle weight"),
    "tilt_rate": Key(0.5, 0.0, 1e6, "1/(rad/s)^2", "tilt rate weight"),
    "lin_acc": Key(1e-3, 1e-9, 1e6, "1/(m/s^2)^2", "linear acceleration input weight R"),
    "tilt_acc": Key(1e-2, 1e-9, 1e6, "1/(rad/s^2)^2", "tilt acceleration input weight R"),
}
WASHOUT = {
    "gain": Key(0.6, 0.0, 10.0, "", "k of the Table 1 high-pass"),
    "hp_omega_rad_s": Key(2.5, 0.01, 100.0, "rad/s", "omega_n1 of the 2nd-order high-pass"),
    "hp_zeta": Key(1.0, 0.1, 10.0, "", "xi of the 2nd-order high-pass"),
    "washout_omega_rad_s": Key(0.3, 0.0, 100.0, "rad/s", "omega_w of the washout pole"),
    "tilt_gain": Key(1.0, 0.0, 10.0, "", "k of the tilt low-pass"),
    "tilt_omega_rad_s": Key(1.0, 0.01, 100.0, "rad/s", "omega_n2 of the tilt low-pass"),
    "tilt_zeta": Key(1.0, 0.1, 10.0, "", "xi of the tilt low-pass"),
    "rate_omega_rad_s": Key(0.2, 0.0, 100.0, "rad/s", "omega_b of the yaw-rate high-pass"),
}
HEXAPOD = {
    "base_joints": Key(None, -50.0, 50.0, "m", "6 base joints [x, y, z], base frame"),
    "platform_joints": Key(
        None, -50.0, 50.0, "m", "6 platform joints [x, y, z], platform frame, i joins base i"
    ),
    "neutral_height_m": Key(None, 0.01, 50.0, "m", "platform origin above base origin at neutral"),
    "length_min_m": Key(None, 0.01, 100.0, "m", "shortest actuator length (joint to joint)"),
    "length_max_m": Key(None, 0.01, 100.0, "m", "longest actuator length (joint to joint)"),
    "velocity_m_s": Key(None, 1e-3, 100.0, "m/s", "largest |actuator length rate|"),
}
RAILS = {
    "x": Key(False, doc="a rail carries x (the hexapod holds the rest)", choices=("true", "false")),
    "y": Key(False, doc="a rail carries y (the hexapod holds the rest)", choices=("true", "false")),
}
SUPERVISOR = {
    # hold, then act (docs/service.md §2): the default outlasts the host stalls of a shared
    # machine (docs/service.md §6) and sits in ros2_control's 0.1-0.5 s input timeouts
    "stale_timeout_s": Key(
        0.25,
        0.002,
        10.0,
        "s",
        "no accepted input for this long -> park; the last input is held unchanged for the "
        "first half and decays to zero over the second",
    ),
    "engage_time_s": Key(2.0, 0.05, 60.0, "s", "duration of the engage ramp"),
    "park_time_s": Key(
        12.0, 0.05, 120.0, "s", "upper bound on the parking manoeuvre (12 s: below perception)"
    ),
    "max_specific_force_m_s2": Key(
        30.0, 1.0, 1000.0, "m/s^2", "input rejected if the magnitude of its specific force is above"
    ),
    "max_angular_rate_rad_s": Key(
        10.0, 0.1, 1000.0, "rad/s", "input rejected if the magnitude of its angular rate is above"
    ),
}
ENGINE = {
    "tick_rate_hz": Key(1000.0, 10.0, 10000.0, "Hz", "online tick rate"),
    "spin_us": Key(
        0.0, 0.0, 5000.0, "us", "busy-wait before deadlines (CPU; off while early start armed)"
    ),
    "realtime_priority": Key(
        50, 0, 99, "", "SCHED_FIFO of the tick (I/O threads one less), 0 = off", integer=True
    ),
    "phase_lock": Key(1, 0, 1, "", "1 = lock the tick phase to the input arrivals", integer=True),
    "phase_target_us": Key(
        50.0, 10.0, 900.0, "us", "locked: inputs arrive this long before the tick starts"
    ),
    "input_wait_us": Key(
        300.0, 0.0, 900.0, "us", "a tick holds its start at most this long for a due, late input"
    ),
    "early_start_us": Key(
        200.0, 0.0, 900.0, "us", "a tick starts once an input is queued this close to its deadline"
    ),
}
SERVICE = {
    "prefix": Key(
        "mca",
        doc="first chunk of every key expression (`<prefix>/<rig>/...`): one zenoh key chunk, "
        "non-empty, without '/', '*', '$', '?', '#' or white space, not starting with '@'",
    ),
    "rig": Key("rig1", doc="rig name, one key space per rig; the same rule as `prefix`"),
    "zenoh_config": Key("", doc="path to a zenoh JSON5 config (relative to this file)"),
    # 10 Hz status and a 50 Hz heartbeat at rest: ~1 % of a core less at idle than 20 and
    # 100 Hz (the zenoh tx thread's cost per message; the issue 12 note has the figures)
    "status_rate_hz": Key(10.0, 1.0, 100.0, "Hz", "status publication rate"),
    "rest_command_rate_hz": Key(
        50.0, 1.0, 10000.0, "Hz", "commands at rest (idle/fault, unchanged) are put this often"
    ),
    "log_dir": Key("logs", doc="directory of MCAP logs (relative to the working dir)"),
    "flush_interval_s": Key(0.05, 0.005, 1.0, "s", "MCAP flush period (crash loss bound)"),
}

# Per-axis defaults that differ from CUEING_COMMON.
AXIS_DEFAULTS: dict[str, dict[str, Any]] = {
    # braking_decel / T_v tuned with `mca tune` over the built-in drives (docs/fidelity.md).
    # reference_decay, reference_trend_s and sway braking_time_s with mpc.horizon 10:
    # tools/mpc_vs_tuned.py on @tune and @test (docs/fidelity.md, second and third studies):
    # surge keeps the constant level (sustained braking and launch) plus a trend, sway
    # predicts a fading level plus a trend (the lane change's reversal) and brakes its rail
    # later.
    "surge": {
        "model": "2dof",
        "braking_decel": 5.0,
        "velocity_time_constant_s": 0.1,
        "reference_trend_s": 0.3,
    },
    "sway": {
        "model": "2dof",
        "braking_time_s": 0.3,
        "braking_decel": 5.0,
        "velocity_time_constant_s": 0.1,
        "reference_decay": 0.9,
        "reference_trend_s": 0.2,
    },
    "heave": {"model": "1dof", "reference_limit": 4.0, "braking_time_s": 0.5, "braking_decel": 0.5},
    "yaw": {
        "model": "1dof",
        "reference_limit": 30.0,
        "braking_time_s": 1.0,
        "braking_decel": 5.0,
        "velocity_time_constant_s": 0.3,
    },
}
AXIS_WEIGHT_DEFAULTS: dict[str, dict[str, Any]] = {
    "heave": {"position": 0.5, "velocity": 0.2},
    "yaw": {"position": 0.05, "velocity": 0.0},
}
WASHOUT_AXIS_DEFAULTS: dict[str, dict[str, Any]] = {
    "heave": {"gain": 0.5, "hp_omega_rad_s": 4.0, "tilt_gain": 0.0},
    "yaw": {"gain": 0.6, "tilt_gain": 0.0},
}


#: Characters a key chunk (``service.prefix``, ``service.rig``) may not hold: the separator,
#: zenoh's wildcards and white space.
KEY_CHUNK_FORBIDDEN = frozenset("/*$?# \t\n\r")


def key_chunk_problem(text: str) -> str | None:
    """Why ``text`` is not a plain zenoh key chunk, or None if it is one."""
    if not text:
        return "is empty"
    bad = sorted(KEY_CHUNK_FORBIDDEN & set(text))
    if bad:
        return f"holds {', '.join(repr(c) for c in bad)}"
    if text.startswith("@"):
        return "starts with '@' (reserved by zenoh)"
    return None


def schema() -> dict[str, dict[str, Key]]:
    """Every documented section and its keys (used by docs and tests)."""
    return {
        "platform.<surge|sway|heave>": TRANSLATION_LIMITS,
        "platform.<roll|pitch|yaw>": ROTATION_LIMITS,
        "platform.hexapod": HEXAPOD,
        "platform.rails": RAILS,
        "mpc": MPC,
        "braking": {"law": Key("table2", doc="table2 | eq14", choices=BRAKING_LAWS)},
        "cueing.<axis>": {**CUEING_COMMON, **CUEING_TABLE, **CUEING_TILT},
        "cueing.<axis>.weights": WEIGHTS,
        "washout.<axis>": WASHOUT,
        "supervisor": SUPERVISOR,
        "engine": ENGINE,
        "service": SERVICE,
    }
