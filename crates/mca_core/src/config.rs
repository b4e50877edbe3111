//! The online configuration carried in each table's metadata (`Table.config`).
//!
//! The JSON is Python's `Config.to_dict()` (SI units, radians; see `docs/config.md`). Python
//! validated it already; this side checks again what it relies on (presence, type, finite,
//! positive) and names the key in every error, e.g. `config: translation.surge.position_m:
//! missing`. Unknown keys are ignored here (they are Python's business and keep newer minor
//! table formats readable).

use serde_json::Value;

use crate::CoreError;

/// The cueing axes in their fixed order (index of `TickInfo.region` etc.).
pub const CUEING_AXES: [&str; 4] = ["surge", "sway", "heave", "yaw"];
/// Index of each cueing axis.
pub const SURGE: usize = 0;
/// Index of the sway axis.
pub const SWAY: usize = 1;
/// Index of the heave axis.
pub const HEAVE: usize = 2;
/// Index of the yaw axis.
pub const YAW: usize = 3;

/// Limits of one platform DOF, in the units of that DOF (m or rad).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DofLimits {
    /// |position| (m) or |angle| (rad) limit.
    pub pos_max: f64,
    /// |velocity| (m/s) or |rate| (rad/s) limit.
    pub vel_max: f64,
    /// |acceleration| (m/s², rad/s²) limit.
    pub acc_max: f64,
}

/// Limits of the 6 platform axes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// x rail.
    pub surge: DofLimits,
    /// y rail.
    pub sway: DofLimits,
    /// z.
    pub heave: DofLimits,
    /// Rotation about x.
    pub roll: DofLimits,
    /// Rotation about y.
    pub pitch: DofLimits,
    /// Rotation about z.
    pub yaw: DofLimits,
}

/// MPC settings the online side needs (the braking condition eq. 12 and gravity).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MpcParams {
    /// Model sample time of eq. (16) (s).
    pub sample_time_s: f64,
    /// Velocity factor c_v of eq. (12).
    pub c_v: f64,
    /// Acceleration factor c_u of eq. (12).
    pub c_u: f64,
    /// Gravity (m/s²).
    pub gravity_m_s2: f64,
}

/// Which braking law bounds the command (config key `braking_law`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BrakingLaw {
    /// Table 2 of the seed: constant-u_thd washout law.
    Table2,
    /// Eq. (12)/(14): the exponential law of the braking condition.
    Eq14,
}

/// How one cueing axis is driven (config key `cueing.<axis>.model`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AxisModel {
    /// 2-DOF explicit MPC (linear + tilt coordination).
    TwoDof,
    /// 1-DOF explicit MPC.
    OneDof,
    /// Classical washout of Table 1.
    Washout,
    /// Not cued: held at neutral.
    Off,
}

/// Per-axis online cueing settings (`cueing.<axis>`). For yaw the "linear" DOF is the yaw
/// rotation (rad, rad/s, rad/s²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisCueing {
    /// Model of the axis.
    pub model: AxisModel,
    /// T of the braking law (s).
    pub braking_time_s: f64,
    /// Parameter-box half width of the reference (m/s²; rad/s for yaw).
    pub reference_limit_m_s2: f64,
    /// u_thd of table 2 (m/s²; rad/s² for yaw).
    pub braking_decel_m_s2: f64,
    /// T_v of the velocity-limit law (s).
    pub velocity_time_constant_s: f64,
    /// T of the tilt braking law (s).
    pub tilt_braking_time_s: f64,
    /// u_thd of the tilt braking law (rad/s²).
    pub tilt_braking_decel_rad_s2: f64,
    /// T_v of the tilt-rate limit law (s).
    pub tilt_rate_time_constant_s: f64,
    /// Time constant of the first-order filter that estimates the reference's rate for a
    /// table with a trend parameter (s; `reference_rate_filter_s`, absent from a config
    /// without a trend: [`DEFAULT_REFERENCE_RATE_FILTER_S`]).
    pub reference_rate_filter_s: f64,
    /// τ of the table's trend predictor (s; `reference_trend_s`, absent from a config
    /// without a trend: 0). Online it keeps the predicted level `r + τ·r'` inside the
    /// reference box (`cueing::axis`).
    pub reference_trend_s: f64,
    /// The cue guard's margin (m/s²; `cue_margin`): an MPC axis's cue is kept between 0
    /// and the reference, widened by this, before the saturation logic. Absent (a table
    /// written before the key): infinite, no guard. Not used on yaw.
    pub cue_margin_m_s2: f64,
}

/// `cueing.<axis>.reference_rate_filter_s` where the config has no trend (and no key).
pub const DEFAULT_REFERENCE_RATE_FILTER_S: f64 = 0.05;

/// Classical washout parameters of one axis (`washout.<axis>`, seed Table 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WashoutParams {
    /// k of the high-pass channel.
    pub gain: f64,
    /// ω_n1 of the 2nd-order high-pass (rad/s).
    pub hp_omega_rad_s: f64,
    /// ξ of the 2nd-order high-pass.
    pub hp_zeta: f64,
    /// ω_w of the washout pole (rad/s).
    pub washout_omega_rad_s: f64,
    /// k of the tilt low-pass (0 = no tilt coordination).
    pub tilt_gain: f64,
    /// ω_n2 of the tilt low-pass (rad/s).
    pub tilt_omega_rad_s: f64,
    /// ξ of the tilt low-pass.
    pub tilt_zeta: f64,
    /// ω_b of the 1st-order high-pass on the rotational rate (rad/s).
    pub rate_omega_rad_s: f64,
}

/// Supervisor settings (`supervisor`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SupervisorParams {
    /// Input older than this while engaging/running → parking (s).
    pub stale_timeout_s: f64,
    /// Duration of the engage ramp (s).
    pub engage_time_s: f64,
    /// Upper bound on the parking manoeuvre (s).
    pub park_time_s: f64,
    /// |specific force| above this → sample rejected (m/s²).
    pub max_specific_force_m_s2: f64,
    /// |angular rate| above this → sample rejected (rad/s).
    pub max_angular_rate_rad_s: f64,
}

/// Engine settings (`engine`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EngineParams {
    /// Online tick rate (Hz).
    pub tick_rate_hz: f64,
    /// Busy-wait before each deadline (µs).
    pub spin_us: f64,
    /// SCHED_FIFO priority, 0 = off.
    pub realtime_priority: u32,
}

/// The whole online configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OnlineConfig {
    /// Platform limits.
    pub limits: Limits,
    /// MPC settings.
    pub mpc: MpcParams,
    /// Braking law.
    pub braking_law: BrakingLaw,
    /// Per cueing axis, in `CUEING_AXES` order.
    pub cueing: [AxisCueing; 4],
    /// Per cueing axis, in `CUEING_AXES` order.
    pub washout: [WashoutParams; 4],
    /// Supervisor.
    pub supervisor: SupervisorParams,
    /// Engine.
    pub engine: EngineParams,
}

fn err(path: &str, why: &str) -> CoreError {
    CoreError::Config(format!("{path}: {why}"))
}

fn node<'a>(root: &'a Value, path: &str) -> Result<&'a Value, CoreError> {
    let mut v = root;
    for key in path.split('.') {
        v = v.get(key).ok_or_else(|| err(path, "missing"))?;
    }
    Ok(v)
}

fn num(root: &Value, path: &str) -> Result<f64, CoreError> {
    let x = node(root, path)?
        .as_f64()
        .ok_or_else(|| err(path, "not a number"))?;
    if x.is_finite() {
        Ok(x)
    } else {
        Err(err(path, "not finite"))
    }
}

fn positive(root: &Value, path: &str) -> Result<f64, CoreError> {
    let x = num(root, path)?;
    if x > 0.0 {
        Ok(x)
    } else {
        Err(err(path, &format!("must be > 0, got {x}")))
    }
}

fn non_negative(root: &Value, path: &str) -> Result<f64, CoreError> {
    let x = num(root, path)?;
    if x >= 0.0 {
        Ok(x)
    } else {
        Err(err(path, &format!("must be >= 0, got {x}")))
    }
}

fn text<'a>(root: &'a Value, path: &str) -> Result<&'a str, CoreError> {
    node(root, path)?
        .as_str()
        .ok_or_else(|| err(path, "not a string"))
}

fn dof(root: &Value, group: &str, axis: &str, keys: [&str; 3]) -> Result<DofLimits, CoreError> {
    let p = |k: &str| positive(root, &format!("{group}.{axis}.{k}"));
    Ok(DofLimits {
        pos_max: p(keys[0])?,
        vel_max: p(keys[1])?,
        acc_max: p(keys[2])?,
    })
}

fn limits(root: &Value) -> Result<Limits, CoreError> {
    let lin = ["position_m", "velocity_m_s", "acceleration_m_s2"];
    let rot = ["angle_rad", "rate_rad_s", "acceleration_rad_s2"];
    Ok(Limits {
        surge: dof(root, "translation", "surge", lin)?,
        sway: dof(root, "translation", "sway", lin)?,
        heave: dof(root, "translation", "heave", lin)?,
        roll: dof(root, "rotation", "roll", rot)?,
        pitch: dof(root, "rotation", "pitch", rot)?,
        yaw: dof(root, "rotation", "yaw", rot)?,
    })
}

fn axis_cueing(root: &Value, axis: &str) -> Result<AxisCueing, CoreError> {
    let key = |k: &str| format!("cueing.{axis}.{k}");
    let model_key = key("model");
    let model = match text(root, &model_key)? {
        "2dof" => AxisModel::TwoDof,
        "1dof" => AxisModel::OneDof,
        "washout" => AxisModel::Washout,
        "off" => AxisModel::Off,
        other => return Err(err(&model_key, &format!("unknown model '{other}'"))),
    };
    if model == AxisModel::TwoDof && !(axis == "surge" || axis == "sway") {
        return Err(err(
            &model_key,
            "'2dof' needs a tilt axis (surge, sway only)",
        ));
    }
    Ok(AxisCueing {
        model,
        braking_time_s: positive(root, &key("braking_time_s"))?,
        reference_limit_m_s2: positive(root, &key("reference_limit"))?,
        braking_decel_m_s2: positive(root, &key("braking_decel"))?,
        velocity_time_constant_s: positive(root, &key("velocity_time_constant_s"))?,
        tilt_braking_time_s: positive(root, &key("tilt_braking_time_s"))?,
        tilt_braking_decel_rad_s2: positive(root, &key("tilt_braking_decel_rad_s2"))?,
        tilt_rate_time_constant_s: positive(root, &key("tilt_rate_time_constant_s"))?,
        reference_rate_filter_s: match node(root, &key("reference_rate_filter_s")) {
            Ok(_) => positive(root, &key("reference_rate_filter_s"))?,
            Err(_) => DEFAULT_REFERENCE_RATE_FILTER_S,
        },
        reference_trend_s: match node(root, &key("reference_trend_s")) {
            Ok(_) => non_negative(root, &key("reference_trend_s"))?,
            Err(_) => 0.0,
        },
        cue_margin_m_s2: match node(root, &key("cue_margin")) {
            Ok(_) => non_negative(root, &key("cue_margin"))?,
            Err(_) => f64::INFINITY,
        },
    })
}

fn washout(root: &Value, axis: &str) -> Result<WashoutParams, CoreError> {
    let key = |k: &str| format!("washout.{axis}.{k}");
    Ok(WashoutParams {
        gain: non_negative(root, &key("gain"))?,
        hp_omega_rad_s: positive(root, &key("hp_omega_rad_s"))?,
        hp_zeta: positive(root, &key("hp_zeta"))?,
        washout_omega_rad_s: non_negative(root, &key("washout_omega_rad_s"))?,
        tilt_gain: non_negative(root, &key("tilt_gain"))?,
        tilt_omega_rad_s: positive(root, &key("tilt_omega_rad_s"))?,
        tilt_zeta: positive(root, &key("tilt_zeta"))?,
        rate_omega_rad_s: non_negative(root, &key("rate_omega_rad_s"))?,
    })
}

impl OnlineConfig {
    /// Parse the online configuration from JSON text (a table's `config`, or
    /// `Config.to_dict()` in Python).
    pub fn from_json_text(text: &str) -> Result<OnlineConfig, CoreError> {
        let root: Value = serde_json::from_str(text)
            .map_err(|e| CoreError::Config(format!("not valid JSON: {e}")))?;
        OnlineConfig::from_json(&root)
    }

    /// Parse the online configuration from `Table.config`.
    pub fn from_json(root: &Value) -> Result<OnlineConfig, CoreError> {
        let braking_law = match text(root, "braking_law")? {
            "table2" => BrakingLaw::Table2,
            "eq14" => BrakingLaw::Eq14,
            other => return Err(err("braking_law", &format!("unknown law '{other}'"))),
        };
        let priority = num(root, "engine.realtime_priority")?;
        if !(0.0..=99.0).contains(&priority) || priority.fract() != 0.0 {
            return Err(err("engine.realtime_priority", "must be an integer 0..=99"));
        }
        Ok(OnlineConfig {
            limits: limits(root)?,
            mpc: MpcParams {
                sample_time_s: positive(root, "mpc.sample_time_s")?,
                c_v: positive(root, "mpc.c_v")?,
                c_u: positive(root, "mpc.c_u")?,
                gravity_m_s2: positive(root, "mpc.gravity_m_s2")?,
            },
            braking_law,
            cueing: [
                axis_cueing(root, "surge")?,
                axis_cueing(root, "sway")?,
                axis_cueing(root, "heave")?,
                axis_cueing(root, "yaw")?,
            ],
            washout: [
                washout(root, "surge")?,
                washout(root, "sway")?,
                washout(root, "heave")?,
                washout(root, "yaw")?,
            ],
            supervisor: SupervisorParams {
                stale_timeout_s: positive(root, "supervisor.stale_timeout_s")?,
                engage_time_s: positive(root, "supervisor.engage_time_s")?,
                park_time_s: positive(root, "supervisor.park_time_s")?,
                max_specific_force_m_s2: positive(root, "supervisor.max_specific_force_m_s2")?,
                max_angular_rate_rad_s: positive(root, "supervisor.max_angular_rate_rad_s")?,
            },
            engine: EngineParams {
                tick_rate_hz: positive(root, "engine.tick_rate_hz")?,
                spin_us: non_negative(root, "engine.spin_us")?,
                realtime_priority: priority as u32,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn default_json() -> Value {
        serde_json::from_str(include_str!("../tests/data/default_config.json")).unwrap()
    }

    #[test]
    fn parses_the_default_config() {
        let c = OnlineConfig::from_json(&default_json()).unwrap();
        assert_eq!(c.limits.surge.pos_max, 2.6);
        assert_eq!(c.limits.heave.acc_max, 4.0);
        assert!((c.limits.pitch.vel_max - 6f64.to_radians()).abs() < 1e-15);
        assert_eq!(c.braking_law, BrakingLaw::Table2);
        assert_eq!(c.cueing[SURGE].model, AxisModel::TwoDof);
        assert_eq!(c.cueing[YAW].model, AxisModel::OneDof);
        assert_eq!(c.mpc.c_u, 0.45);
        assert_eq!(c.washout[HEAVE].tilt_gain, 0.0);
        assert_eq!(c.supervisor.stale_timeout_s, 0.25);
        assert_eq!(c.engine.tick_rate_hz, 1000.0);
    }

    #[test]
    fn errors_name_the_key() {
        let cases: [(&str, Value, &str); 5] = [
            (
                "braking_law",
                "eq15".into(),
                "braking_law: unknown law 'eq15'",
            ),
            (
                "mpc",
                serde_json::json!({"c_v": 1.0}),
                "mpc.sample_time_s: missing",
            ),
            (
                "supervisor",
                serde_json::json!(3),
                "supervisor.stale_timeout_s: missing",
            ),
            (
                "engine",
                serde_json::json!({"tick_rate_hz": "fast"}),
                "engine.",
            ),
            (
                "cueing",
                serde_json::json!({}),
                "cueing.surge.model: missing",
            ),
        ];
        for (key, value, want) in cases {
            let mut j = default_json();
            j[key] = value;
            let e = OnlineConfig::from_json(&j).unwrap_err().to_string();
            assert!(e.starts_with("config: ") && e.contains(want), "{key}: {e}");
        }
        let mut j = default_json();
        j["cueing"]["heave"]["model"] = "2dof".into();
        let e = OnlineConfig::from_json(&j).unwrap_err().to_string();
        assert!(e.contains("cueing.heave.model"), "{e}");
        let mut j = default_json();
        j["washout"]["yaw"]["gain"] = (-0.1).into();
        let e = OnlineConfig::from_json(&j).unwrap_err().to_string();
        assert!(e.contains("washout.yaw.gain: must be >= 0"), "{e}");
    }
}
