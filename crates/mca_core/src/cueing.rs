//! One tick of all cueing axes: reference → law (explicit MPC table or classical washout) →
//! saturation + viability guard → platform integration → 19-column command.
//!
//! Per tick, for each axis: θ is built from the platform state and the held reference
//! (surge ref = fx, sway ref = fy, heave ref = fz − g, yaw ref = r), clamped into the table's
//! box and located; the first move `u*(θ)` is clamped by `saturation::DofBounds::saturate`
//! and integrated exactly at the tick dt. The law is evaluated **every tick with the current
//! state** (receding horizon at the tick rate, docs/saturation.md): the table's
//! `sample_time_s` is the model step of the prediction only. Outside Engaging/Running the
//! supervisor's laws replace the cue (hold, park, fastest stop), through the same clamps.
//!
//! The command row holds the state *at* the tick time and the acceleration applied *from* it.
//! `tick` allocates nothing (fixed-size buffers; `tests/no_alloc.rs` proves it) and is
//! deterministic (same table + inputs → bit-identical rows).

use crate::braking::BrakingParams;
use crate::config::{
    AxisModel, DofLimits, Limits, OnlineConfig, CUEING_AXES, HEAVE, SURGE, SWAY, YAW,
};
use crate::locate::Location;
use crate::platform::DofState;
use crate::sample::{col, validate, Counters, InputVerdict, PlatformCommand, RejectReason};
use crate::sample::{TickInfo, VehicleSample};
use crate::saturation::{Bound, DofBounds};
use crate::supervisor::{ControlRequest, Supervisor, SupervisorState};
use crate::table::{AxisTable, Table};
use crate::washout::{WashoutAxis, WashoutKind};
use crate::CoreError;

/// Which law drives the cueing axes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Algorithm {
    /// The tables' explicit MPC (axes configured `washout` / `off` keep that).
    ExplicitMpc,
    /// The classical washout of Table 1 on every axis not configured `off`.
    ClassicalWashout,
}

/// Parking: return to neutral along a velocity field whose linear part has the rate
/// ω = `PARK_OMEGA_TIMES / park_time_s`.
const PARK_OMEGA_TIMES: f64 = 24.0;
/// Parking and holding use at most this fraction of each DOF's acceleration limit.
const SOFT_ACC_FRACTION: f64 = 0.5;
/// Idle holds still: velocity decays with this time constant (s).
const HOLD_TAU_S: f64 = 0.25;
/// "At neutral": |pos| and |vel| below this fraction of their limits on every DOF.
const NEUTRAL_REL: f64 = 1e-3;

#[derive(Clone, Debug)]
enum Drive {
    Mpc(Box<AxisTable>),
    Washout(Box<WashoutAxis>),
    Off,
}

/// What the supervisor lets the axes do this tick.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Mode {
    Cue(f64),
    Park(f64),
    Hold,
    Stop,
}

#[derive(Clone, Debug)]
struct Axis {
    drive: Drive,
    lin: DofState,
    lin_bounds: DofBounds,
    /// The tilt DOF (surge: pitch, sway: roll); None for heave and yaw.
    tilt: Option<(DofState, DofBounds)>,
    /// Platform angle = tilt_sign · model tilt.
    tilt_sign: f64,
}

fn soft(u: f64, l: &DofLimits) -> f64 {
    let a = SOFT_ACC_FRACTION * l.acc_max;
    u.clamp(-a, a)
}

fn mode_law(mode: Mode, s: DofState, b: &DofBounds, dt_s: f64) -> f64 {
    match mode {
        Mode::Park(w) => {
            // Velocity field towards neutral: −sign(x)·min(v_max, √(a·|x|), ω|x|) (the √ branch
            // brakes at a/2, so it is trackable with a), tracked with gain 4ω.
            let l = &b.limits;
            let a = SOFT_ACC_FRACTION * l.acc_max;
            let d = s.pos.abs();
            let v_des = -s.pos.signum() * l.vel_max.min((a * d).sqrt()).min(w * d);
            soft(4.0 * w * (v_des - s.vel), l)
        }
        Mode::Hold => soft(-s.vel / HOLD_TAU_S, &b.limits),
        Mode::Stop => b.stop_command(s, dt_s),
        Mode::Cue(_) => 0.0,
    }
}

fn at_neutral(s: DofState, l: &DofLimits) -> bool {
    s.pos.abs() <= NEUTRAL_REL * l.pos_max && s.vel.abs() <= NEUTRAL_REL * l.vel_max
}

/// The explicit law of table `t` for the axis state `lin` (and `tilt`) and `reference`: θ
/// clamped into the box, then located; the first move `u` (its first `t.n_u` entries).
fn mpc_law(t: &AxisTable, lin: DofState, tilt: DofState, reference: f64) -> ([f64; 2], Location) {
    let mut theta = [0.0; 5];
    let n = t.n_theta;
    if n == 5 {
        theta = [lin.pos, lin.vel, tilt.pos, tilt.vel, reference];
    } else {
        theta[..3].copy_from_slice(&[lin.pos, lin.vel, reference]);
    }
    t.clamp_to_box(&mut theta[..n]);
    let mut u = [0.0; 2];
    let loc = t.evaluate_into(&theta[..n], &mut u[..t.n_u]);
    (u, loc)
}

impl Axis {
    /// The tilt DOF's state (zero for heave and yaw).
    fn tilt_state(&self) -> DofState {
        self.tilt.map(|(s, _)| s).unwrap_or_default()
    }

    /// Law accelerations (linear, tilt) and the table location, for `Mode::Cue`.
    fn cue_law(&mut self, reference: f64, dt_s: f64) -> (f64, Option<f64>, Option<(u32, bool)>) {
        let (lin, tilt) = (self.lin, self.tilt_state());
        match &mut self.drive {
            Drive::Mpc(t) => {
                let (u, loc) = mpc_law(t, lin, tilt, reference);
                let tilt_u = (t.n_u == 2).then_some(u[1]);
                (u[0], tilt_u, Some((loc.region, loc.inside)))
            }
            Drive::Washout(w) => {
                let (a, b) = w.step(reference, lin, tilt, dt_s);
                (a, self.tilt.is_some().then_some(b), None)
            }
            Drive::Off => (0.0, None, None),
        }
    }

    /// This tick's clamped accelerations, the bounds that set them and the table location.
    fn control(&mut self, mode: Mode, reference: f64, park: f64, dt_s: f64) -> AxisTick {
        let (lin_law, tilt_law, loc) = match mode {
            Mode::Cue(alpha) => match self.drive {
                Drive::Off => (
                    mode_law(Mode::Park(park), self.lin, &self.lin_bounds, dt_s),
                    None,
                    None,
                ),
                _ => self.cue_law(alpha * reference, dt_s),
            },
            m => (mode_law(m, self.lin, &self.lin_bounds, dt_s), None, None),
        };
        let lin = if mode == Mode::Stop {
            self.lin_bounds.guard(self.lin, lin_law, Bound::None, dt_s)
        } else {
            self.lin_bounds.saturate(self.lin, lin_law, dt_s)
        };
        let tilt = self.tilt.map(|(s, b)| {
            let law = match (mode, tilt_law) {
                (Mode::Cue(_), Some(u)) => u,
                (Mode::Cue(_), None) => mode_law(Mode::Park(park), s, &b, dt_s),
                (m, _) => mode_law(m, s, &b, dt_s),
            };
            if mode == Mode::Stop {
                b.guard(s, law, Bound::None, dt_s)
            } else {
                b.saturate(s, law, dt_s)
            }
        });
        AxisTick {
            lin_acc: lin.acc,
            lin_bound: lin.bound,
            tilt_acc: tilt.map_or(0.0, |t| t.acc),
            tilt_bound: tilt.map_or(Bound::None, |t| t.bound),
            loc,
        }
    }

    fn integrate(&mut self, t: &AxisTick, dt_s: f64) {
        self.lin.step(t.lin_acc, dt_s);
        if let Some((s, _)) = &mut self.tilt {
            s.step(t.tilt_acc, dt_s);
        }
    }

    fn at_neutral(&self) -> bool {
        at_neutral(self.lin, &self.lin_bounds.limits)
            && self.tilt.is_none_or(|(s, b)| at_neutral(s, &b.limits))
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct AxisTick {
    lin_acc: f64,
    lin_bound: Bound,
    tilt_acc: f64,
    tilt_bound: Bound,
    loc: Option<(u32, bool)>,
}

/// The online cueing of all axes with its supervisor. `Send`; owns clones of the tables.
#[derive(Clone, Debug)]
pub struct Cueing {
    cfg: OnlineConfig,
    axes: [Axis; 4],
    supervisor: Supervisor,
    supervised: bool,
    dt_s: f64,
    park_omega_rad_s: f64,
    tick: u64,
    held: VehicleSample,
    last_seq: Option<u64>,
    last_input_tick: Option<u64>,
    counters: Counters,
}

fn dof_bounds(limits: DofLimits, t_s: f64, decel: f64, tv_s: f64, cfg: &OnlineConfig) -> DofBounds {
    DofBounds {
        limits,
        braking: BrakingParams {
            pos_max: limits.pos_max,
            braking_time_s: t_s,
            braking_decel: decel,
            c_v: cfg.mpc.c_v,
            c_u: cfg.mpc.c_u,
        },
        law: cfg.braking_law,
        vel_time_constant_s: tv_s,
    }
}

fn build_axis(
    i: usize,
    table: &Table,
    algorithm: Algorithm,
    cfg: &OnlineConfig,
    dt_s: f64,
) -> Result<Axis, CoreError> {
    let name = CUEING_AXES[i];
    let c = &cfg.cueing[i];
    let l = &cfg.limits;
    let lin_limits = [l.surge, l.sway, l.heave, l.yaw][i];
    let lin_bounds = dof_bounds(
        lin_limits,
        c.braking_time_s,
        c.braking_decel,
        c.velocity_time_constant_s,
        cfg,
    );
    let tilt_limits = match i {
        SURGE => Some(l.pitch),
        SWAY => Some(l.roll),
        _ => None,
    };
    let tilt = tilt_limits.map(|tl| {
        let b = dof_bounds(
            tl,
            c.tilt_braking_time_s,
            c.tilt_braking_decel_rad_s2,
            c.tilt_rate_time_constant_s,
            cfg,
        );
        (DofState::default(), b)
    });
    let model = match (algorithm, c.model) {
        (_, AxisModel::Off) => AxisModel::Off,
        (Algorithm::ClassicalWashout, _) => AxisModel::Washout,
        (_, m) => m,
    };
    let mut tilt_sign = if i == SURGE { -1.0 } else { 1.0 };
    let drive = match model {
        AxisModel::Off => Drive::Off,
        AxisModel::Washout => {
            let kind = if i == YAW {
                WashoutKind::Rate
            } else {
                WashoutKind::Linear
            };
            let tilt_max = tilt_limits.map(|tl| tl.pos_max);
            let p = &cfg.washout[i];
            Drive::Washout(Box::new(WashoutAxis::new(
                p,
                kind,
                tilt_max,
                cfg.mpc.gravity_m_s2,
                dt_s,
            )))
        }
        AxisModel::TwoDof | AxisModel::OneDof => {
            let want = if model == AxisModel::TwoDof {
                (5, 2)
            } else {
                (3, 1)
            };
            let t = table.axis(name).ok_or_else(|| {
                CoreError::Config(format!(
                    "cueing.{name}.model: the table has no axis '{name}'"
                ))
            })?;
            if (t.n_theta, t.n_u) != want {
                return Err(CoreError::Config(format!(
                    "cueing.{name}.model: the table's axis has n_theta={}, n_u={} (expected {}, {})",
                    t.n_theta, t.n_u, want.0, want.1
                )));
            }
            if model == AxisModel::TwoDof {
                tilt_sign = t.tilt_sign;
            }
            Drive::Mpc(Box::new(t.clone()))
        }
    };
    Ok(Axis {
        drive,
        lin: DofState::default(),
        lin_bounds,
        tilt,
        tilt_sign,
    })
}

impl Cueing {
    /// Cueing of every axis from a loaded table at the tick `tick_dt_s`. `supervised = false`:
    /// offline cueing, starts Running at neutral, no engage ramp, no stale-input parking.
    pub fn new(
        table: &Table,
        algorithm: Algorithm,
        tick_dt_s: f64,
        supervised: bool,
    ) -> Result<Cueing, CoreError> {
        if !(tick_dt_s.is_finite() && tick_dt_s > 0.0 && tick_dt_s <= 1.0) {
            return Err(CoreError::BadArgument(format!(
                "tick_dt_s must be in (0, 1] s, got {tick_dt_s}"
            )));
        }
        let cfg = OnlineConfig::from_json(&table.config)?;
        let axes = [
            build_axis(SURGE, table, algorithm, &cfg, tick_dt_s)?,
            build_axis(SWAY, table, algorithm, &cfg, tick_dt_s)?,
            build_axis(HEAVE, table, algorithm, &cfg, tick_dt_s)?,
            build_axis(YAW, table, algorithm, &cfg, tick_dt_s)?,
        ];
        let g = cfg.mpc.gravity_m_s2;
        Ok(Cueing {
            supervisor: Supervisor::new(&cfg.supervisor, tick_dt_s, supervised),
            park_omega_rad_s: PARK_OMEGA_TIMES / cfg.supervisor.park_time_s,
            cfg,
            axes,
            supervised,
            dt_s: tick_dt_s,
            tick: 0,
            held: VehicleSample {
                specific_force_m_s2: [0.0, 0.0, g],
                ..VehicleSample::default()
            },
            last_seq: None,
            last_input_tick: None,
            counters: Counters::default(),
        })
    }

    /// Validate and hand over a sample (it is the reference from the next tick on).
    /// Non-finite, out of range, duplicate or older seq → rejected, counted, previous
    /// reference held.
    pub fn push_input(&mut self, sample: &VehicleSample) -> InputVerdict {
        let s = &self.cfg.supervisor;
        let verdict = validate(
            sample,
            self.last_seq,
            s.max_specific_force_m_s2,
            s.max_angular_rate_rad_s,
        );
        let c = &mut self.counters;
        match verdict {
            InputVerdict::Accepted => {
                c.accepted += 1;
                self.held = *sample;
                self.last_seq = Some(sample.seq);
                self.last_input_tick = Some(self.tick);
            }
            InputVerdict::Rejected(RejectReason::NonFinite) => c.rejected_nonfinite += 1,
            InputVerdict::Rejected(RejectReason::OutOfRange) => c.rejected_range += 1,
            InputVerdict::Rejected(_) => c.rejected_order += 1,
        }
        verdict
    }

    /// Operator request; invalid transitions → `CoreError::Transition`.
    pub fn request(&mut self, req: ControlRequest) -> Result<(), CoreError> {
        let before = self.supervisor.state();
        self.supervisor.request(req, self.tick)?;
        if before != SupervisorState::Engaging
            && self.supervisor.state() == SupervisorState::Engaging
        {
            for a in &mut self.axes {
                if let Drive::Washout(w) = &mut a.drive {
                    w.reset();
                }
            }
        }
        Ok(())
    }

    fn references(&self) -> [f64; 4] {
        let f = &self.held.specific_force_m_s2;
        [
            f[0],
            f[1],
            f[2] - self.cfg.mpc.gravity_m_s2,
            self.held.angular_rate_rad_s[2],
        ]
    }

    /// Advance one tick. Allocation-free. Writes the command; returns diagnostics.
    pub fn tick(&mut self, out: &mut PlatformCommand) -> TickInfo {
        let dt = self.dt_s;
        let neutral = self.axes.iter().all(Axis::at_neutral);
        self.supervisor
            .update(self.tick, self.last_input_tick, neutral, self.supervised);
        let state = self.supervisor.state();
        let park = self.park_omega_rad_s;
        let mode = match state {
            SupervisorState::Engaging | SupervisorState::Running => {
                Mode::Cue(self.supervisor.ramp(self.tick))
            }
            SupervisorState::Parking => Mode::Park(park),
            SupervisorState::Idle => Mode::Hold,
            SupervisorState::Fault => Mode::Stop,
        };
        let refs = self.references();
        let mut ticks = [AxisTick::default(); 4];
        let mut info = TickInfo {
            tick: self.tick,
            state,
            input_seq: self.last_seq.unwrap_or(0),
            region: [-1; 4],
            inside: [true; 4],
            ..TickInfo::default()
        };
        let mut fallback = false;
        for (i, axis) in self.axes.iter_mut().enumerate() {
            let t = axis.control(mode, refs[i], park, dt);
            if let Some((region, inside)) = t.loc {
                info.region[i] = region as i32;
                info.inside[i] = inside;
                fallback |= !inside;
            }
            info.active_bound[i] = t.lin_bound as u8;
            if i < 2 {
                info.tilt_bound[i] = t.tilt_bound as u8;
            }
            ticks[i] = t;
        }
        self.write_row(&ticks, out);
        for (axis, t) in self.axes.iter_mut().zip(&ticks) {
            axis.integrate(t, dt);
        }
        self.counters.fallback_ticks += u64::from(fallback);
        self.counters.ticks += 1;
        self.tick += 1;
        info
    }

    /// Bring into the cache what the next tick's point location reads: each MPC axis
    /// locates θ of its current state and held reference, and the result is dropped. The
    /// next tick's θ differs only by the inputs that arrive meanwhile, so its descent and
    /// leaf are (nearly always) the same. Changes nothing; allocation-free. The engine calls
    /// it before spinning to the deadline: the tick then runs on warm data (a tick after a
    /// 1 ms sleep otherwise reads the table from memory).
    pub fn warm(&self) {
        let refs = self.references();
        for (axis, &reference) in self.axes.iter().zip(&refs) {
            if let Drive::Mpc(t) = &axis.drive {
                std::hint::black_box(mpc_law(t, axis.lin, axis.tilt_state(), reference));
            }
        }
    }

    fn write_row(&self, t: &[AxisTick; 4], out: &mut PlatformCommand) {
        let g = self.cfg.mpc.gravity_m_s2;
        let r = &mut out.row;
        let [surge, sway, heave, yaw] = &self.axes;
        let tilt = |a: &Axis| a.tilt.map_or(DofState::default(), |(s, _)| s);
        let (pitch, roll) = (tilt(surge), tilt(sway));
        let pitch_rad = surge.tilt_sign * pitch.pos;
        let roll_rad = sway.tilt_sign * roll.pos;
        r[col::T] = self.tick as f64 * self.dt_s;
        for (k, a) in [surge, sway, heave].into_iter().enumerate() {
            r[col::POS + k] = a.lin.pos;
            r[col::VEL + k] = a.lin.vel;
            r[col::ACC + k] = t[k].lin_acc;
        }
        r[col::ANGLE] = roll_rad;
        r[col::ANGLE + 1] = pitch_rad;
        r[col::ANGLE + 2] = yaw.lin.pos;
        r[col::RATE] = sway.tilt_sign * roll.vel;
        r[col::RATE + 1] = surge.tilt_sign * pitch.vel;
        r[col::RATE + 2] = yaw.lin.vel;
        r[col::FORCE] = t[SURGE].lin_acc - g * pitch_rad.sin();
        r[col::FORCE + 1] = t[SWAY].lin_acc + g * roll_rad.sin();
        r[col::FORCE + 2] = t[HEAVE].lin_acc + g * roll_rad.cos() * pitch_rad.cos();
    }

    /// Current supervisor state.
    pub fn state(&self) -> SupervisorState {
        self.supervisor.state()
    }

    /// Counts since start.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// Configured limits of the 6 platform axes.
    pub fn limits(&self) -> &Limits {
        &self.cfg.limits
    }

    /// The parsed online configuration.
    pub fn config(&self) -> &OnlineConfig {
        &self.cfg
    }

    /// The tick period (s).
    pub fn tick_dt_s(&self) -> f64 {
        self.dt_s
    }
}

#[cfg(test)]
#[path = "cueing_tests.rs"]
mod tests;
