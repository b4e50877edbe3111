//! One cueing axis: its drive (explicit MPC table, classical washout or off), its linear
//! and tilt DOF with their bounds, and the law of each supervisor mode, clamped.

use super::reference_rate::{cut_to_box, ReferenceRate};
use super::{Algorithm, FirstMove};
use crate::config::{AxisModel, DofLimits, OnlineConfig, CUEING_AXES, SURGE, YAW};
use crate::locate::Location;
use crate::platform::DofState;
use crate::saturation::{Bound, DofBounds};
use crate::table::{AxisTable, Table};
use crate::transition::{self, DofKind, ParkPlan, TiltPark};
use crate::walk::WalkState;
use crate::washout::{WashoutAxis, WashoutKind};
use crate::CoreError;

/// Holding an `off` axis at neutral uses the park field's rate ω = `PARK_OMEGA_TIMES /
/// park_time_s` (the park itself: `transition`).
pub(super) const PARK_OMEGA_TIMES: f64 = transition::PARK_OMEGA_TIMES;
/// Holding uses at most this fraction of each DOF's acceleration limit.
const SOFT_ACC_FRACTION: f64 = 0.5;
/// Idle holds still: velocity decays with this time constant (s).
const HOLD_TAU_S: f64 = 0.25;
/// "At neutral": |pos| and |vel| below this fraction of their limits on every DOF.
const NEUTRAL_REL: f64 = 1e-3;

#[derive(Clone, Debug)]
pub(super) enum Drive {
    Mpc(Box<AxisTable>),
    Washout(Box<WashoutAxis>),
    Off,
}

/// What the supervisor lets the axes do this tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Mode {
    /// Cue, the reference scaled by the engage ramp times the hold weight of a gap in the
    /// input (each 0 → 1).
    Cue {
        ramp: f64,
    },
    /// Return to neutral along a velocity field of linear rate `omega_rad_s`.
    Park {
        omega_rad_s: f64,
    },
    Hold,
    Stop,
}

#[derive(Clone, Debug)]
pub(super) struct Axis {
    pub(super) drive: Drive,
    pub(super) lin: DofState,
    pub(super) lin_bounds: DofBounds,
    /// The tilt DOF (surge: pitch, sway: roll); None for heave and yaw.
    pub(super) tilt: Option<(DofState, DofBounds)>,
    /// Platform angle = tilt_sign · model tilt.
    pub(super) tilt_sign: f64,
    /// The park's budgets of the linear and the tilt DOF, fixed when Parking starts.
    pub(super) park: [ParkPlan; 2],
    /// What the linear DOF's park budget starts from (yaw: a rotation).
    lin_kind: DofKind,
    gravity_m_s2: f64,
    /// The tracked reference's filtered rate: θ's last entry, for a table with a trend
    /// parameter only (None: nothing is estimated).
    reference_rate: Option<ReferenceRate>,
    /// Where the last point location of the cue ended (a table with neighbour lists walks
    /// from it: `walk.rs`); reset outside the cue.
    pub(super) walk: WalkState,
    /// The reference box's half width and the trend's τ (`reference_trend_s`) of an MPC
    /// axis with a trend parameter: the predicted level `r + τ·r'` is kept in the box.
    trend_box: Option<(f64, f64)>,
    /// The cue guard's margin (m/s²; infinite: no guard, as on yaw and non-MPC axes).
    pub(super) cue_margin_m_s2: f64,
}

fn soft(u: f64, l: &DofLimits) -> f64 {
    let a = SOFT_ACC_FRACTION * l.acc_max;
    u.clamp(-a, a)
}

fn mode_law(mode: Mode, s: DofState, b: &DofBounds, dt_s: f64) -> f64 {
    match mode {
        Mode::Park { omega_rad_s: w } => {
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
        Mode::Cue { .. } => 0.0,
    }
}

/// The rate θ carries: the estimate `rate`, cut so that the level the trend predicts,
/// `reference + τ·rate`, stays inside the reference box ±R the table was built for
/// (`trend_box` = (R, τ); None: no trend). At a sharp onset (braking: −3 m/s² and the box's
/// −30 m/s³ in the first 0.1 s) the raw trend predicts −12 m/s², a level beyond the box, and
/// the MPC answers it by moving the rail the wrong way first to make room
/// (docs/saturation.md §1).
fn table_rate(trend_box: Option<(f64, f64)>, reference: f64, rate: f64) -> f64 {
    match trend_box {
        Some((limit, tau_s)) => cut_to_box(rate, reference, limit, tau_s),
        None => rate,
    }
}

fn at_neutral(s: DofState, l: &DofLimits) -> bool {
    s.pos.abs() <= NEUTRAL_REL * l.pos_max && s.vel.abs() <= NEUTRAL_REL * l.vel_max
}

/// θ of an MPC axis (eq. 16: `[pos, vel, tilt, tilt rate, ref]`, 1-DOF `[pos, vel, ref]`;
/// a table with a trend parameter has the reference's rate after them), clamped into the
/// table's box; the first `t.n_theta` entries are used.
fn theta_of(t: &AxisTable, lin: DofState, tilt: DofState, reference: f64, rate: f64) -> [f64; 6] {
    let mut theta = [0.0; 6];
    let n = t.n_theta;
    if t.n_u == 2 {
        theta = [lin.pos, lin.vel, tilt.pos, tilt.vel, reference, rate];
    } else {
        theta[..4].copy_from_slice(&[lin.pos, lin.vel, reference, rate]);
    }
    t.clamp_to_box(&mut theta[..n]);
    theta
}

/// The explicit law of table `t` for the axis state `lin` (and `tilt`), `reference` and its
/// `rate`: θ clamped into the box, then located (walking from `walk` on a table with
/// neighbour lists, which it updates); the first move `u` (its first `t.n_u` entries).
pub(super) fn mpc_law(
    t: &AxisTable,
    lin: DofState,
    tilt: DofState,
    reference: f64,
    rate: f64,
    walk: &mut WalkState,
) -> ([f64; 2], Location) {
    let theta = theta_of(t, lin, tilt, reference, rate);
    let mut u = [0.0; 2];
    let loc = t.evaluate_walk(&theta[..t.n_theta], walk, &mut u[..t.n_u]);
    (u, loc)
}

impl Axis {
    /// The tilt DOF's state (zero for heave and yaw).
    pub(super) fn tilt_state(&self) -> DofState {
        self.tilt.map(|(s, _)| s).unwrap_or_default()
    }

    /// The reference's filtered rate as of the last cue tick (0 without a trend), as the
    /// table reads it for `reference` (`table_rate`).
    pub(super) fn reference_rate(&self, reference: f64) -> f64 {
        let rate = self.reference_rate.map_or(0.0, |r| r.rate());
        table_rate(self.trend_box, reference, rate)
    }

    /// The cue guard: the rail's law `a` cut so that the cue it gives with the tilt's
    /// `g·sin θ` lies between 0 and `reference`, widened by the margin. The MPC's plan may
    /// cue the wrong way or beyond the vehicle to prepare what it predicts; the guard keeps
    /// such a cue under the perception threshold. The saturation logic acts after it, so
    /// the limits still come first (docs/saturation.md §1).
    fn guard_cue(&self, a: f64, reference: f64) -> f64 {
        let m = self.cue_margin_m_s2;
        if !m.is_finite() {
            return a;
        }
        let felt = self
            .tilt
            .map_or(0.0, |(s, _)| self.gravity_m_s2 * s.pos.sin());
        let lo = reference.min(0.0) - m;
        let hi = reference.max(0.0) + m;
        (a + felt).max(lo).min(hi) - felt
    }

    /// Law accelerations (linear, tilt) and the table location, for `Mode::Cue`. An MPC
    /// axis takes its first move from `law` instead of its table when one is given (no
    /// location then).
    fn cue_law<'a>(
        &mut self,
        reference: f64,
        dt_s: f64,
        law: Option<(usize, &mut (dyn FirstMove + 'a))>,
    ) -> (f64, Option<f64>, Option<(u32, bool)>) {
        let (lin, tilt, trend_box) = (self.lin, self.tilt_state(), self.trend_box);
        match &mut self.drive {
            Drive::Mpc(t) => {
                let raw = self
                    .reference_rate
                    .as_mut()
                    .map_or(0.0, |r| r.update(reference));
                let rate = table_rate(trend_box, reference, raw);
                let (u, loc) = match law {
                    Some((axis, law)) => {
                        let theta = theta_of(t, lin, tilt, reference, rate);
                        let mut u = [0.0; 2];
                        law.first_move(axis, &theta[..t.n_theta], &mut u[..t.n_u]);
                        (u, None)
                    }
                    None => {
                        let (u, loc) = mpc_law(t, lin, tilt, reference, rate, &mut self.walk);
                        (u, Some((loc.region, loc.inside)))
                    }
                };
                let tilt_u = (t.n_u == 2).then_some(u[1]);
                (u[0], tilt_u, loc)
            }
            Drive::Washout(w) => {
                let (a, b) = w.step(reference, lin, tilt, dt_s);
                (a, self.tilt.is_some().then_some(b), None)
            }
            Drive::Off => (0.0, None, None),
        }
    }

    /// This tick's clamped accelerations, the bounds that set them and the table location.
    pub(super) fn control<'a>(
        &mut self,
        mode: Mode,
        reference: f64,
        park_omega_rad_s: f64,
        dt_s: f64,
        law: Option<(usize, &mut (dyn FirstMove + 'a))>,
    ) -> AxisTick {
        // the rate is of the cue's reference: forgotten in every other mode
        let cueing = matches!(mode, Mode::Cue { .. });
        if let Some(r) = self.reference_rate.as_mut().filter(|_| !cueing) {
            r.reset();
        }
        if !cueing {
            self.walk.reset();
        }
        let (lin_law, tilt_law, loc) = match mode {
            Mode::Cue { ramp } => match self.drive {
                Drive::Off => (
                    mode_law(
                        Mode::Park {
                            omega_rad_s: park_omega_rad_s,
                        },
                        self.lin,
                        &self.lin_bounds,
                        dt_s,
                    ),
                    None,
                    None,
                ),
                _ => {
                    let r = ramp * reference;
                    let (lin_law, tilt_law, loc) = self.cue_law(r, dt_s, law);
                    (self.guard_cue(lin_law, r), tilt_law, loc)
                }
            },
            Mode::Park { .. } => {
                let (lin_law, tilt_law) = self.park_laws();
                (lin_law, tilt_law, None)
            }
            m => (mode_law(m, self.lin, &self.lin_bounds, dt_s), None, None),
        };
        // the e-stop, and a park whose planned return keeps off it: the viability guard alone
        let guarded = matches!(mode, Mode::Park { .. }) && self.park[0].guarded;
        let lin = if mode == Mode::Stop || guarded {
            self.lin_bounds.guard(self.lin, lin_law, Bound::None, dt_s)
        } else {
            self.lin_bounds.saturate(self.lin, lin_law, dt_s)
        };
        let tilt = self.tilt.map(|(s, b)| {
            let law = match (mode, tilt_law) {
                (Mode::Cue { ramp }, Some(u)) if ramp < 1.0 => transition::cap_rate(u, s, dt_s),
                (Mode::Cue { .. }, Some(u)) => u,
                (Mode::Park { .. }, Some(u)) => u,
                (Mode::Cue { .. }, None) => mode_law(
                    Mode::Park {
                        omega_rad_s: park_omega_rad_s,
                    },
                    s,
                    &b,
                    dt_s,
                ),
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

    /// Fix the park's budgets for the current state (`transition::fit_budget`).
    pub(super) fn plan_park(&mut self, park_time_s: f64) {
        let l = self.lin_bounds.limits;
        self.park[0] = transition::fit_budget(self.lin, &l, self.lin_kind, park_time_s);
        if let Some((s, b)) = self.tilt {
            self.park[1] = transition::fit_budget(s, &b.limits, DofKind::Rotation, park_time_s);
            let tilt = TiltPark {
                state: s,
                bounds: &b,
                plan: self.park[1],
            };
            self.park[0].coordinate(
                self.lin,
                &self.lin_bounds,
                &tilt,
                self.gravity_m_s2,
                park_time_s,
            );
        }
    }

    /// The park laws of the rail and the tilt: tilt-coordinated on a 2-DOF axis
    /// (`ParkPlan::laws`).
    fn park_laws(&self) -> (f64, Option<f64>) {
        match self.tilt {
            Some((s, _)) => {
                let (a, u) = self.park[0].laws(&self.park[1], self.lin, s, self.gravity_m_s2);
                (a, Some(u))
            }
            None => (self.park[0].field(self.lin), None),
        }
    }

    pub(super) fn integrate(&mut self, t: &AxisTick, dt_s: f64) {
        self.lin.step(t.lin_acc, dt_s);
        if let Some((s, _)) = &mut self.tilt {
            s.step(t.tilt_acc, dt_s);
        }
    }

    pub(super) fn at_neutral(&self) -> bool {
        at_neutral(self.lin, &self.lin_bounds.limits)
            && self.tilt.is_none_or(|(s, b)| at_neutral(s, &b.limits))
    }
}

#[derive(Clone, Copy, Debug, Default)]
pub(super) struct AxisTick {
    pub(super) lin_acc: f64,
    pub(super) lin_bound: Bound,
    pub(super) tilt_acc: f64,
    pub(super) tilt_bound: Bound,
    pub(super) loc: Option<(u32, bool)>,
}

/// The online cueing of all axes with its supervisor. `Send`; owns clones of the tables.
pub(super) fn build_axis(
    i: usize,
    table: &Table,
    algorithm: Algorithm,
    cfg: &OnlineConfig,
    dt_s: f64,
) -> Result<Axis, CoreError> {
    let name = CUEING_AXES[i];
    let c = &cfg.cueing[i];
    let (lin_bounds, tilt_bounds) = DofBounds::of_axis(cfg, i);
    let tilt = tilt_bounds.map(|b| (DofState::default(), b));
    let tilt_limits = tilt_bounds.map(|b| b.limits);
    let model = match (algorithm, c.model) {
        (_, AxisModel::Off) => AxisModel::Off,
        (Algorithm::ClassicalWashout, _) => AxisModel::Washout,
        (_, m) => m,
    };
    let mut tilt_sign = if i == SURGE { -1.0 } else { 1.0 };
    let mut reference_rate = None;
    let mut trend_box = None;
    let mut cue_margin_m_s2 = f64::INFINITY;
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
            // n_theta + 1: the reference's rate (a trend parameter) after the reference
            if t.n_u != want.1 || !(t.n_theta == want.0 || t.n_theta == want.0 + 1) {
                return Err(CoreError::Config(format!(
                    "cueing.{name}.model: the table's axis has n_theta={}, n_u={} (expected \
                     {} or {} with a trend, {})",
                    t.n_theta,
                    t.n_u,
                    want.0,
                    want.0 + 1,
                    want.1
                )));
            }
            if model == AxisModel::TwoDof {
                tilt_sign = t.tilt_sign;
            }
            if t.n_theta == want.0 + 1 {
                reference_rate = Some(ReferenceRate::new(c.reference_rate_filter_s, dt_s));
                if c.reference_trend_s > 0.0 {
                    trend_box = Some((c.reference_limit_m_s2, c.reference_trend_s));
                }
            }
            if i != YAW {
                cue_margin_m_s2 = c.cue_margin_m_s2;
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
        park: [ParkPlan::default(); 2],
        lin_kind: if i == YAW {
            DofKind::Rotation
        } else {
            DofKind::Linear
        },
        gravity_m_s2: cfg.mpc.gravity_m_s2,
        reference_rate,
        walk: WalkState::default(),
        trend_box,
        cue_margin_m_s2,
    })
}
