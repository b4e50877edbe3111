//! Hexapod geometry, inverse kinematics and Jacobian, closed form and allocation-free.
//!
//! Pose `q = [x, y, z, roll, pitch, yaw]` (m, rad), pose rate `q̇` (m/s, rad/s: the time
//! derivatives of those six numbers, not a body angular velocity). With `r_i = R·b_i`,
//! `d_i = p + r_i − a_i`, `l_i = |d_i|` and `u_i = d_i / l_i`:
//!
//! ```text
//! l̇_i = u_i·ṗ + Σ_j q̇_j · (k_j × r_i)·u_i = J_i · q̇
//! ```
//!
//! where `k_j` is the axis the `j`-th angle turns about, in the base frame
//! (`R = Rz·Ry·Rx`): yaw about `e_z`, pitch about `Rz·e_y`, roll about `Rz·Ry·e_x` (the first
//! column of `R`). So row `i` of the Jacobian is `[u_i, (r_i × u_i)·k_roll, (r_i × u_i)·k_pitch,
//! (r_i × u_i)·e_z]` (the triple product reordered), with the `x`/`y` entries zero when rails
//! carry those axes.

use crate::CoreError;

/// Number of actuators of a hexapod.
pub const ACTUATORS: usize = 6;

/// A 3-vector in metres.
pub type Vec3 = [f64; 3];

/// Six actuator set-points: lengths (joint to joint, m) and length rates (m/s).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Actuators {
    /// Actuator lengths, m.
    pub length_m: [f64; ACTUATORS],
    /// Actuator length rates, m/s.
    pub rate_m_s: [f64; ACTUATORS],
}

/// Geometry of a hexapod: joint positions, neutral height, and which axes rails carry.
#[derive(Clone, Debug, PartialEq)]
pub struct Hexapod {
    base_m: [Vec3; ACTUATORS],
    platform_m: [Vec3; ACTUATORS],
    neutral_height_m: f64,
    rails_xy: [bool; 2],
}

pub(crate) fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(crate) fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `R·b` and the roll and pitch axes `k_roll`, `k_pitch` of `R = Rz(yaw)·Ry(pitch)·Rx(roll)`.
struct Rotation {
    m: [Vec3; 3],
    k_roll: Vec3,
    k_pitch: Vec3,
}

impl Rotation {
    fn new(roll_rad: f64, pitch_rad: f64, yaw_rad: f64) -> Self {
        let (sr, cr) = roll_rad.sin_cos();
        let (sp, cp) = pitch_rad.sin_cos();
        let (sy, cy) = yaw_rad.sin_cos();
        let m = [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ];
        Rotation {
            m,
            k_roll: [m[0][0], m[1][0], m[2][0]],
            k_pitch: [-sy, cy, 0.0],
        }
    }

    fn apply(&self, b: Vec3) -> Vec3 {
        [dot(self.m[0], b), dot(self.m[1], b), dot(self.m[2], b)]
    }
}

impl Hexapod {
    /// A hexapod from its six base joints (base frame), six platform joints (platform frame,
    /// joint `i` to base joint `i`), the neutral height of the platform frame above the base
    /// frame, and whether rails carry `x` and `y`.
    ///
    /// # Errors
    /// [`CoreError::Config`] naming the field when a coordinate is not finite or an actuator
    /// has zero length at neutral.
    pub fn new(
        base_m: [Vec3; ACTUATORS],
        platform_m: [Vec3; ACTUATORS],
        neutral_height_m: f64,
        rails_xy: [bool; 2],
    ) -> Result<Self, CoreError> {
        for (name, joints) in [("base_joints", &base_m), ("platform_joints", &platform_m)] {
            for (i, j) in joints.iter().enumerate() {
                if !j.iter().all(|c| c.is_finite()) {
                    return Err(CoreError::Config(format!(
                        "platform.hexapod.{name}[{i}] = {j:?} is not finite"
                    )));
                }
            }
        }
        if !neutral_height_m.is_finite() {
            return Err(CoreError::Config(format!(
                "platform.hexapod.neutral_height_m = {neutral_height_m} is not finite"
            )));
        }
        let hexapod = Hexapod {
            base_m,
            platform_m,
            neutral_height_m,
            rails_xy,
        };
        let mut out = Actuators::default();
        hexapod.solve(&[0.0; 6], &[0.0; 6], &mut out);
        if let Some(i) = out.length_m.iter().position(|l| *l < 1e-9) {
            return Err(CoreError::Config(format!(
                "platform.hexapod: actuator {} has zero length at the neutral pose",
                i + 1
            )));
        }
        Ok(hexapod)
    }

    /// Base joints, m, base frame.
    pub fn base_m(&self) -> &[Vec3; ACTUATORS] {
        &self.base_m
    }

    /// Platform joints, m, platform frame.
    pub fn platform_m(&self) -> &[Vec3; ACTUATORS] {
        &self.platform_m
    }

    /// Height of the platform frame above the base frame at the neutral pose, m.
    pub fn neutral_height_m(&self) -> f64 {
        self.neutral_height_m
    }

    /// Whether rails carry `[x, y]` (then the hexapod sees zero for those).
    pub fn rails_xy(&self) -> [bool; 2] {
        self.rails_xy
    }

    /// The platform origin `p` the hexapod holds for `pose` (rails axes zeroed).
    pub(crate) fn origin(&self, pose: &[f64; 6]) -> Vec3 {
        let x = if self.rails_xy[0] { 0.0 } else { pose[0] };
        let y = if self.rails_xy[1] { 0.0 } else { pose[1] };
        [x, y, self.neutral_height_m + pose[2]]
    }

    /// Lengths and length rates of the six actuators at `pose` moving at `rate` (pose order
    /// `x, y, z, roll, pitch, yaw`; m, rad, m/s, rad/s), written into `out`.
    /// Allocation-free: the hot path of every tick.
    pub fn solve(&self, pose: &[f64; 6], rate: &[f64; 6], out: &mut Actuators) {
        let rot = Rotation::new(pose[3], pose[4], pose[5]);
        let p = self.origin(pose);
        let v = self.origin_rate(rate);
        // Σ_j q̇_j k_j once per pose: then l̇_i = (d_i·ṗ + (r_i × d_i)·ω) / l_i, the rows of
        // `jacobian` applied to the rate without forming them.
        let omega = [
            rot.k_roll[0] * rate[3] + rot.k_pitch[0] * rate[4],
            rot.k_roll[1] * rate[3] + rot.k_pitch[1] * rate[4],
            rot.k_roll[2] * rate[3] + rate[5],
        ];
        for i in 0..ACTUATORS {
            let r = rot.apply(self.platform_m[i]);
            let d = sub([p[0] + r[0], p[1] + r[1], p[2] + r[2]], self.base_m[i]);
            let l = dot(d, d).sqrt();
            out.length_m[i] = l;
            out.rate_m_s[i] = (dot(d, v) + dot(cross(r, d), omega)) / l;
        }
    }

    /// The Jacobian `∂l_i/∂q_j` at `pose` (row per actuator, column per pose DOF), into `out`.
    pub fn jacobian(&self, pose: &[f64; 6], out: &mut [[f64; 6]; ACTUATORS]) {
        let rot = Rotation::new(pose[3], pose[4], pose[5]);
        let p = self.origin(pose);
        for (i, row_out) in out.iter_mut().enumerate() {
            let (_, row) = self.row(&rot, p, i);
            *row_out = row;
            if self.rails_xy[0] {
                row_out[0] = 0.0;
            }
            if self.rails_xy[1] {
                row_out[1] = 0.0;
            }
        }
    }

    /// `R·b_i − a_i` at `angles = [roll, pitch, yaw]`: actuator `i`'s vector minus the origin.
    pub(crate) fn joint_offset(&self, angles: &[f64; 3], i: usize) -> Vec3 {
        let rot = Rotation::new(angles[0], angles[1], angles[2]);
        sub(rot.apply(self.platform_m[i]), self.base_m[i])
    }

    /// Row `i` of the Jacobian at `pose` (the x/y entries zero on rails).
    pub fn jacobian_row(&self, pose: &[f64; 6], i: usize) -> [f64; 6] {
        let rot = Rotation::new(pose[3], pose[4], pose[5]);
        let (_, mut row) = self.row(&rot, self.origin(pose), i);
        for (axis, on_rails) in self.rails_xy.iter().enumerate() {
            if *on_rails {
                row[axis] = 0.0;
            }
        }
        row
    }

    fn origin_rate(&self, rate: &[f64; 6]) -> Vec3 {
        let vx = if self.rails_xy[0] { 0.0 } else { rate[0] };
        let vy = if self.rails_xy[1] { 0.0 } else { rate[1] };
        [vx, vy, rate[2]]
    }

    /// Length of actuator `i` and its Jacobian row (x/y entries not yet zeroed for rails).
    fn row(&self, rot: &Rotation, p: Vec3, i: usize) -> (f64, [f64; 6]) {
        let r = rot.apply(self.platform_m[i]);
        let d = sub([p[0] + r[0], p[1] + r[1], p[2] + r[2]], self.base_m[i]);
        let l = dot(d, d).sqrt();
        let u = [d[0] / l, d[1] / l, d[2] / l];
        let ru = cross(r, u);
        (
            l,
            [
                u[0],
                u[1],
                u[2],
                dot(ru, rot.k_roll),
                dot(ru, rot.k_pitch),
                ru[2],
            ],
        )
    }
}
