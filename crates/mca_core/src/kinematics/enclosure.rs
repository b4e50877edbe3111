//! Interval enclosures of one actuator's length and length-rate terms over a box of poses.
//!
//! The rotated platform joint `r = R·b` over a box of angles is enclosed twice and the two
//! intersected: the natural interval extension of `Rz·(Ry·(Rx·b))`, and the mean-value form
//! `r(m) + Σ_j g_j(box)·(θ_j − m_j)` around the box centre `m`, with `g_j = k_j × r` the
//! derivative along angle `j` (see `hexapod.rs`). The first is tight on wide boxes, the
//! second (error quadratic in the width) on narrow ones.

use super::hexapod::Vec3;
use super::interval::{cross3, dot3, Iv, Iv3};

/// A box of poses `x, y, z, roll, pitch, yaw` (m, rad), as the hexapod sees them: the
/// position entries are the platform origin `p` (neutral height included, rails axes `[0, 0]`).
pub type PoseIv = [Iv; 6];

fn point3(v: Vec3) -> Iv3 {
    [Iv::point(v[0]), Iv::point(v[1]), Iv::point(v[2])]
}

/// Sines, cosines and the rotated joint over a box of angles.
struct Rotated {
    r: Iv3,
    k_roll: Iv3,
    k_pitch: Iv3,
}

fn rotate(b: &Iv3, roll: Iv, pitch: Iv, yaw: Iv) -> Rotated {
    let (sr, cr) = (roll.sin(), roll.cos());
    let (sp, cp) = (pitch.sin(), pitch.cos());
    let (sy, cy) = (yaw.sin(), yaw.cos());
    let v1 = [
        b[0],
        cr.times(b[1]).minus(sr.times(b[2])),
        sr.times(b[1]).plus(cr.times(b[2])),
    ];
    let v2 = [
        cp.times(v1[0]).plus(sp.times(v1[2])),
        v1[1],
        cp.times(v1[2]).minus(sp.times(v1[0])),
    ];
    let r = [
        cy.times(v2[0]).minus(sy.times(v2[1])),
        sy.times(v2[0]).plus(cy.times(v2[1])),
        v2[2],
    ];
    let zero = Iv::point(0.0);
    Rotated {
        r,
        k_roll: [cy.times(cp), sy.times(cp), zero.minus(sp)],
        k_pitch: [zero.minus(sy), cy, zero],
    }
}

/// An enclosure of `R·b` over the angle box `ang = [roll, pitch, yaw]`, with the roll and
/// pitch axes over the same box.
pub(crate) fn rotated_joint(b: Vec3, ang: &[Iv; 3]) -> (Iv3, Iv3, Iv3) {
    let bi = point3(b);
    let natural = rotate(&bi, ang[0], ang[1], ang[2]);
    let centre = rotate(
        &bi,
        Iv::point(ang[0].mid()),
        Iv::point(ang[1].mid()),
        Iv::point(ang[2].mid()),
    );
    let z_axis = [Iv::point(0.0), Iv::point(0.0), Iv::point(1.0)];
    let g = [
        cross3(&natural.k_roll, &natural.r),
        cross3(&natural.k_pitch, &natural.r),
        cross3(&z_axis, &natural.r),
    ];
    let mut r = natural.r;
    for (c, r_c) in r.iter_mut().enumerate() {
        let mut mv = centre.r[c];
        for (j, g_j) in g.iter().enumerate() {
            let offset = ang[j].minus(Iv::point(ang[j].mid()));
            mv = mv.plus(g_j[c].times(offset));
        }
        *r_c = r_c.meet(mv);
    }
    (r, natural.k_roll, natural.k_pitch)
}

/// The joint-to-joint vector `d = p + r − a` over the box, and `p − a`.
fn difference(pose: &PoseIv, r: &Iv3, a: Vec3) -> (Iv3, Iv3) {
    let pa = [
        pose[0].minus(Iv::point(a[0])),
        pose[1].minus(Iv::point(a[1])),
        pose[2].minus(Iv::point(a[2])),
    ];
    ([pa[0].plus(r[0]), pa[1].plus(r[1]), pa[2].plus(r[2])], pa)
}

/// Sum of the squares' lower and upper bounds of an interval vector.
fn norm_sq(d: &Iv3) -> Iv {
    d[0].sqr().plus(d[1].sqr()).plus(d[2].sqr())
}

/// An enclosure of actuator length `|p + R·b − a|` over the pose box. Exact in `p` for a
/// given `r` (each component of `d` ranges over its own interval).
pub(crate) fn length(pose: &PoseIv, b: Vec3, a: Vec3) -> Iv {
    let ang = [pose[3], pose[4], pose[5]];
    let (r, _, _) = rotated_joint(b, &ang);
    let (d, _) = difference(pose, &r, a);
    norm_sq(&d).sqrt()
}

/// `x / sqrt(x² + rest)` for reals in the point intervals, outward rounded.
fn direction_cosine(x: f64, rest: f64) -> Iv {
    if x == 0.0 {
        return Iv::point(0.0);
    }
    let xi = Iv::point(x);
    let den = xi.sqr().plus(Iv::point(rest)).sqrt();
    // den > 0 since x != 0.
    xi.over(den).unwrap_or(Iv::new(-1.0, 1.0))
}

/// The exact range of each component of `u = d / |d|` over the box `d` (each is monotone in
/// its own component and in the others' squared sum), outward rounded.
fn unit_direction(d: &Iv3) -> Iv3 {
    std::array::from_fn(|k| {
        let (mut rest_lo, mut rest_hi) = (0.0, 0.0);
        for (m, d_m) in d.iter().enumerate() {
            if m != k {
                rest_lo += d_m.mig() * d_m.mig();
                rest_hi += d_m.mag() * d_m.mag();
            }
        }
        // Outward: the sums above are rounded, widen them before use.
        let rest_lo = rest_lo * (1.0 - 1e-15);
        let rest_hi = rest_hi * (1.0 + 1e-15);
        let hi = if d[k].hi >= 0.0 {
            direction_cosine(d[k].hi, rest_lo)
        } else {
            direction_cosine(d[k].hi, rest_hi)
        };
        let lo = if d[k].lo <= 0.0 {
            direction_cosine(d[k].lo, rest_lo)
        } else {
            direction_cosine(d[k].lo, rest_hi)
        };
        Iv::new(lo.lo.max(-1.0), hi.hi.min(1.0))
    })
}

/// An upper bound on `max |l̇|` over the pose box for rates in the symmetric box
/// `|q̇_j| <= w_j`: `Σ_j w_j · max |J_j|` (the rate enters linearly, so the worst rate sits at a
/// corner with signs matching the row). `None` when the box may hold a zero-length actuator.
///
/// With `u = d / |d|` enclosed component by component exactly over the box of `d`, the
/// entries are `J_x,y,z = u_k` and `J_roll,pitch,yaw = (r × u)·k_j = (k_j × r)·u`.
pub(crate) fn rate_bound(pose: &PoseIv, b: Vec3, a: Vec3, w: &[f64; 6]) -> Option<f64> {
    let ang = [pose[3], pose[4], pose[5]];
    let (r, k_roll, k_pitch) = rotated_joint(b, &ang);
    let (d, _) = difference(pose, &r, a);
    if norm_sq(&d).lo <= 0.0 {
        return None;
    }
    let u = unit_direction(&d);
    let mut total = Iv::point(0.0);
    for k in 0..3 {
        if w[k] != 0.0 {
            total = total.plus(Iv::point(u[k].mag()).times(Iv::point(w[k])));
        }
    }
    let z_axis = [Iv::point(0.0), Iv::point(0.0), Iv::point(1.0)];
    for (j, axis) in [k_roll, k_pitch, z_axis].iter().enumerate() {
        if w[3 + j] != 0.0 {
            let t = dot3(&cross3(axis, &r), &u);
            total = total.plus(Iv::point(t.mag()).times(Iv::point(w[3 + j])));
        }
    }
    Some(total.hi)
}
