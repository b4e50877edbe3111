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

//!
//! | file | job |
//! |---|---|
//! | `mod.rs` | [`Cueing`]: inputs, requests, the tick, the command row |
//! | `axis.rs` | one axis: its drive, DOF states and bounds, the law of each mode |
//! | `reference_rate.rs` | the filtered rate of the reference, for a table with a trend |

mod axis;
mod reference_rate;

use crate::config::{Limits, OnlineConfig, HEAVE, SURGE, SWAY, YAW};
use crate::platform::DofState;
use crate::sample::{col, validate, Counters, InputVerdict, PlatformCommand, RejectReason};
use crate::sample::{TickInfo, VehicleSample};
use crate::supervisor::{ControlRequest, Supervisor, SupervisorState, TransitionCause};
use crate::table::Table;
use crate::CoreError;
use axis::{build_axis, mpc_law, Axis, AxisTick, Drive, Mode, PARK_OMEGA_TIMES};

/// A first move that replaces the tables' explicit law on every MPC axis, e.g. the same
/// mp-QP solved online (the implicit-MPC baseline): everything else of the tick (θ, box
/// clamp, saturation, supervisor, integration) stays the core's own.
pub trait FirstMove {
    /// Write the first move `u` (`n_u` entries) of cueing axis `axis` (`config::SURGE`..) at
    /// the clamped parameter vector `theta`.
    fn first_move(&mut self, axis: usize, theta: &[f64], u: &mut [f64]);
}

/// Which law drives the cueing axes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Algorithm {
    /// The tables' explicit MPC (axes configured `washout` / `off` keep that).
    ExplicitMpc,
    /// The classical washout of Table 1 on every axis not configured `off`.
    ClassicalWashout,
}

/// Parking: return to neutral along a velocity field whose linear part has the rate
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
        self.tick_by(out, None)
    }

    /// As [`Cueing::tick`], with the first move of every MPC axis from `law`.
    pub fn tick_with(&mut self, out: &mut PlatformCommand, law: &mut dyn FirstMove) -> TickInfo {
        self.tick_by(out, Some(law))
    }

    fn tick_by(
        &mut self,
        out: &mut PlatformCommand,
        mut law: Option<&mut (dyn FirstMove + '_)>,
    ) -> TickInfo {
        let dt = self.dt_s;
        let neutral = self.axes.iter().all(Axis::at_neutral);
        self.supervisor
            .update(self.tick, self.last_input_tick, neutral, self.supervised);
        let state = self.supervisor.state();
        if state == SupervisorState::Parking && self.supervisor.entered_tick() == self.tick {
            let park_time_s = self.cfg.supervisor.park_time_s;
            for axis in &mut self.axes {
                axis.plan_park(park_time_s);
            }
        }
        let park = self.park_omega_rad_s;
        let mode = match state {
            // hold, then act: the held reference fades out before a stale-input park
            SupervisorState::Engaging | SupervisorState::Running => Mode::Cue {
                ramp: self.supervisor.ramp(self.tick)
                    * self.supervisor.hold_weight(self.tick, self.last_input_tick),
            },
            SupervisorState::Parking => Mode::Park { omega_rad_s: park },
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
            let t = axis.control(mode, refs[i], park, dt, law.as_deref_mut().map(|l| (i, l)));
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
                let rate = axis.reference_rate(reference);
                let mut walk = axis.walk; // a copy: warming changes nothing
                let law = mpc_law(t, axis.lin, axis.tilt_state(), reference, rate, &mut walk);
                std::hint::black_box(law);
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

    /// Why the supervisor entered its current state.
    pub fn transition_cause(&self) -> TransitionCause {
        self.supervisor.cause()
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
mod tests;
