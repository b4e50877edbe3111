//! The proof that a per-DOF box of poses and rates keeps every actuator within its length
//! and speed limits, and the largest such box with the configured proportions.
//!
//! **Lengths.** For each actuator, a depth-first branch and bound over boxes of the three
//! angles: on a box, [`enclosure::length`] encloses the length over every position of the
//! position box and every angle of the angle box (outward-rounded interval arithmetic). A box
//! whose enclosure lies inside `[length_min_m, length_max_m]` is proven; otherwise the length
//! at the box centre with the worst position is computed, and if it violates a limit that
//! pose is a counterexample; otherwise the box is halved along its widest angle and both
//! halves are examined. The box is proven when every leaf is; a search that runs out of its
//! budget proves nothing (the answer is then "not proven", never "proven").
//!
//! **Speeds.** `l̇ = J(q)·q̇` is linear in `q̇`, so over the symmetric rate box the largest
//! `|l̇|` at a pose is `Σ_j w_j |J_j(q)|`. A best-first branch and bound over the six pose
//! dimensions bounds its maximum over the pose box from above ([`enclosure::rate_bound`]) and
//! below (its value at box centres); it stops when the two agree to `RATE_REL_TOL`. The upper
//! bound is sound whatever the stopping point.
//!
//! **Largest box.** Positions and angles are scaled by one factor `s` (rails axes excluded),
//! the largest `s` for which the length proof succeeds found by doubling and bisection to
//! `SCALE_REL_TOL`; the rates are then scaled by `v_max / U` with `U` the sound upper bound on
//! `max |l̇|` for the configured rates over that pose box.

use std::collections::BinaryHeap;

use super::enclosure::{self, PoseIv};
use super::hexapod::{Hexapod, ACTUATORS};
use super::interval::Iv;
use crate::CoreError;

/// Boxes one actuator's length search may examine before it gives up (not proven).
const LENGTH_BUDGET: usize = 200_000;
/// Boxes the speed search may examine per actuator.
const RATE_BUDGET: usize = 30_000;
/// Relative gap between the speed bound's upper and lower bounds at which it stops.
pub const RATE_REL_TOL: f64 = 1e-2;
/// Relative precision of the scale bisection.
pub const SCALE_REL_TOL: f64 = 1e-3;
/// Largest angle any derived box may reach, rad (60°: the proof's domain).
pub const ANGLE_CAP_RAD: f64 = std::f64::consts::FRAC_PI_3;

/// Actuator length and speed limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActuatorLimits {
    /// Shortest allowed length, m.
    pub length_min_m: f64,
    /// Longest allowed length, m.
    pub length_max_m: f64,
    /// Largest allowed `|length rate|`, m/s.
    pub velocity_m_s: f64,
}

/// A pose where an actuator leaves (or might leave) its limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Witness {
    /// Actuator index, 0-based.
    pub actuator: usize,
    /// Pose `x, y, z, roll, pitch, yaw` (m, rad; z from neutral).
    pub pose: [f64; 6],
    /// Rate `q̇` (m/s, rad/s; zeros for a length witness).
    pub rate: [f64; 6],
    /// The actuator's length (m) or length rate (m/s) there.
    pub value: f64,
}

/// The answer of a proof.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Verdict {
    /// Every pose and rate in the box keeps every actuator within its limits.
    Proven,
    /// The witness really violates a limit.
    Violated(Witness),
    /// The search ran out of budget near the witness (the closest it got to a violation).
    Unproven(Witness),
}

/// A box `|q_j| <= half_j` of poses (m, rad) and of rates (m/s, rad/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DofBox {
    /// Half-widths of the pose box.
    pub pose: [f64; 6],
    /// Half-widths of the rate box.
    pub rate: [f64; 6],
}

/// The hexapod's view of a pose box: origin intervals (neutral height added, rails at 0).
fn pose_intervals(hex: &Hexapod, half: &[f64; 6]) -> PoseIv {
    let mut out = [Iv::point(0.0); 6];
    for (j, h) in half.iter().enumerate() {
        out[j] = Iv::new(-h, *h);
    }
    for (o, on_rails) in out.iter_mut().zip(hex.rails_xy()) {
        if on_rails {
            *o = Iv::point(0.0);
        }
    }
    out[2] = out[2].plus(Iv::point(hex.neutral_height_m()));
    out
}

/// The command pose of the hexapod-view point `q` (z back to "from neutral").
fn command_pose(hex: &Hexapod, q: &[f64; 6]) -> [f64; 6] {
    let mut pose = *q;
    pose[2] -= hex.neutral_height_m();
    pose
}

fn widest(bx: &PoseIv, dims: std::ops::Range<usize>) -> usize {
    dims.max_by(|&a, &b| bx[a].width().total_cmp(&bx[b].width()))
        .unwrap_or(3)
}

fn split(bx: &PoseIv, j: usize) -> (PoseIv, PoseIv) {
    let m = bx[j].mid();
    let (mut lo, mut hi) = (*bx, *bx);
    lo[j] = Iv::new(bx[j].lo, m);
    hi[j] = Iv::new(m, bx[j].hi);
    (lo, hi)
}

/// The worst positions for actuator `i` at the box's centre angles: the longest and the
/// shortest lengths over the position box, with their poses.
fn extreme_points(hex: &Hexapod, bx: &PoseIv, i: usize) -> [(f64, [f64; 6]); 2] {
    let angles = [bx[3].mid(), bx[4].mid(), bx[5].mid()];
    let c = hex.joint_offset(&angles, i);
    let mut far = [0.0, 0.0, 0.0, angles[0], angles[1], angles[2]];
    let mut near = far;
    for k in 0..3 {
        far[k] = if c[k] >= 0.0 { bx[k].hi } else { bx[k].lo };
        near[k] = (-c[k]).clamp(bx[k].lo, bx[k].hi);
    }
    [far, near].map(|q| {
        let d: [f64; 3] = std::array::from_fn(|k| q[k] + c[k]);
        (
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt(),
            command_pose(hex, &q),
        )
    })
}

/// Prove every actuator's length stays within `[length_min_m, length_max_m]` for every pose
/// with `|q_j| <= pose_half_j`.
pub fn prove_lengths(hex: &Hexapod, limits: &ActuatorLimits, pose_half: &[f64; 6]) -> Verdict {
    let root = pose_intervals(hex, pose_half);
    for i in 0..ACTUATORS {
        let (a, b) = (hex.base_m()[i], hex.platform_m()[i]);
        let mut stack = vec![root];
        let mut examined = 0usize;
        while let Some(bx) = stack.pop() {
            let len = enclosure::length(&bx, b, a);
            if len.lo >= limits.length_min_m && len.hi <= limits.length_max_m {
                continue;
            }
            let [(l_far, far), (l_near, near)] = extreme_points(hex, &bx, i);
            let witness = |value: f64, pose: [f64; 6]| Witness {
                actuator: i,
                pose,
                rate: [0.0; 6],
                value,
            };
            if l_far > limits.length_max_m {
                return Verdict::Violated(witness(l_far, far));
            }
            if l_near < limits.length_min_m {
                return Verdict::Violated(witness(l_near, near));
            }
            examined += 1;
            let j = widest(&bx, 3..6);
            if examined >= LENGTH_BUDGET || bx[j].width() < 1e-12 {
                let (value, pose) = if len.hi > limits.length_max_m {
                    (l_far, far)
                } else {
                    (l_near, near)
                };
                return Verdict::Unproven(witness(value, pose));
            }
            let (lo, hi) = split(&bx, j);
            stack.push(lo);
            stack.push(hi);
        }
    }
    Verdict::Proven
}

/// A sound upper bound on `max |l̇_i|` over every pose with `|q_j| <= pose_half_j`, every rate
/// with `|q̇_j| <= rate_half_j` and every actuator, with the best pose and rate found (a lower
/// bound on that maximum).
///
/// # Errors
/// [`CoreError::Config`] when an actuator may have zero length inside the box.
pub fn rate_bound(
    hex: &Hexapod,
    pose_half: &[f64; 6],
    rate_half: &[f64; 6],
) -> Result<(f64, Witness), CoreError> {
    let mut w = *rate_half;
    for (w_j, on_rails) in w.iter_mut().zip(hex.rails_xy()) {
        if on_rails {
            *w_j = 0.0;
        }
    }
    let root = pose_intervals(hex, pose_half);
    let mut upper = 0.0f64;
    let mut best = Witness {
        actuator: 0,
        pose: [0.0; 6],
        rate: [0.0; 6],
        value: 0.0,
    };
    for i in 0..ACTUATORS {
        let (u, found) = rate_bound_one(hex, &root, i, &w)?;
        upper = upper.max(u);
        if found.value > best.value {
            best = found;
        }
    }
    Ok((upper, best))
}

struct Node {
    upper: f64,
    bx: PoseIv,
}

impl PartialEq for Node {
    fn eq(&self, o: &Self) -> bool {
        self.upper.total_cmp(&o.upper).is_eq()
    }
}
impl Eq for Node {}
impl PartialOrd for Node {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Node {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.upper.total_cmp(&o.upper)
    }
}

/// The speed of actuator `i` at the centre of `bx` for the worst rate corner.
fn centre_speed(hex: &Hexapod, bx: &PoseIv, i: usize, w: &[f64; 6]) -> Witness {
    let q: [f64; 6] = std::array::from_fn(|j| bx[j].mid());
    let pose = command_pose(hex, &q);
    let row = hex.jacobian_row(&pose, i);
    let rate: [f64; 6] = std::array::from_fn(|j| w[j].copysign(row[j]));
    let value = (0..6).map(|j| row[j] * rate[j]).sum();
    Witness {
        actuator: i,
        pose,
        rate,
        value,
    }
}

fn rate_bound_one(
    hex: &Hexapod,
    root: &PoseIv,
    i: usize,
    w: &[f64; 6],
) -> Result<(f64, Witness), CoreError> {
    let (a, b) = (hex.base_m()[i], hex.platform_m()[i]);
    let bound = |bx: &PoseIv| {
        enclosure::rate_bound(bx, b, a, w).ok_or_else(|| {
            CoreError::Config(format!(
                "platform.hexapod: actuator {} may reach zero length inside the box",
                i + 1
            ))
        })
    };
    let mut best = centre_speed(hex, root, i, w);
    let mut heap = BinaryHeap::new();
    heap.push(Node {
        upper: bound(root)?,
        bx: *root,
    });
    let mut examined = 0usize;
    while let Some(node) = heap.pop() {
        if node.upper <= best.value * (1.0 + RATE_REL_TOL) || examined >= RATE_BUDGET {
            return Ok((node.upper, best));
        }
        examined += 1;
        let (lo, hi) = split(&node.bx, widest(&node.bx, 0..6));
        for child in [lo, hi] {
            let seen = centre_speed(hex, &child, i, w);
            if seen.value > best.value {
                best = seen;
            }
            heap.push(Node {
                upper: bound(&child)?.min(node.upper),
                bx: child,
            });
        }
    }
    Ok((best.value, best))
}

/// The verdict for a whole box: lengths first, then speeds.
///
/// # Errors
/// [`CoreError::Config`] when an actuator may have zero length inside the box.
pub fn prove(hex: &Hexapod, limits: &ActuatorLimits, bx: &DofBox) -> Result<Verdict, CoreError> {
    let lengths = prove_lengths(hex, limits, &bx.pose);
    if lengths != Verdict::Proven {
        return Ok(lengths);
    }
    let (upper, best) = rate_bound(hex, &bx.pose, &bx.rate)?;
    Ok(if upper <= limits.velocity_m_s {
        Verdict::Proven
    } else if best.value > limits.velocity_m_s {
        Verdict::Violated(best)
    } else {
        Verdict::Unproven(best)
    })
}

/// The largest box with the proportions of `shape` that [`prove`] proves: positions and
/// angles scaled by one factor (axes on rails kept as given), rates by another.
///
/// # Errors
/// [`CoreError::Config`] when the neutral pose itself leaves the strokes, or `shape` has no
/// non-zero pose or rate half-width for the hexapod.
pub fn largest_box(
    hex: &Hexapod,
    limits: &ActuatorLimits,
    shape: &DofBox,
) -> Result<DofBox, CoreError> {
    if let Verdict::Violated(w) | Verdict::Unproven(w) = prove_lengths(hex, limits, &[0.0; 6]) {
        return Err(CoreError::Config(format!(
            "platform.hexapod: actuator {} is {:.4} m long at the neutral pose, outside \
             [length_min_m, length_max_m] = [{}, {}]",
            w.actuator + 1,
            w.value,
            limits.length_min_m,
            limits.length_max_m
        )));
    }
    let hexapod_axes: Vec<usize> = (0..6).filter(|&j| j >= 2 || !hex.rails_xy()[j]).collect();
    if hexapod_axes.iter().all(|&j| shape.pose[j] == 0.0) {
        return Err(CoreError::Config(
            "platform: every limit the hexapod holds is 0; nothing to scale".into(),
        ));
    }
    let scaled = |s: f64| {
        let mut pose = shape.pose;
        for &j in &hexapod_axes {
            pose[j] *= s;
        }
        pose
    };
    let max_angle = shape.pose[3..].iter().copied().fold(0.0, f64::max);
    let cap = if max_angle > 0.0 {
        ANGLE_CAP_RAD / max_angle
    } else {
        f64::INFINITY
    };
    let passes = |s: f64| prove_lengths(hex, limits, &scaled(s)) == Verdict::Proven;
    let (mut lo, mut hi) = (0.0, 1.0f64.min(cap));
    while passes(hi) {
        lo = hi;
        if hi >= cap {
            break;
        }
        hi = (2.0 * hi).min(cap);
    }
    if lo < hi {
        while hi - lo > SCALE_REL_TOL * hi {
            let mid = 0.5 * (lo + hi);
            if passes(mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
    }
    let pose = scaled(lo);
    let (upper, _) = rate_bound(hex, &pose, &shape.rate)?;
    // A hair under v_max / U so that re-running the bound on the scaled box (the same search,
    // its figures rounded differently) still proves it.
    let rate_scale = if upper > 0.0 {
        limits.velocity_m_s / upper * (1.0 - 1e-9)
    } else {
        1.0
    };
    let mut rate = shape.rate;
    for &j in &hexapod_axes {
        rate[j] *= rate_scale;
    }
    Ok(DofBox { pose, rate })
}
