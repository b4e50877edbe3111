//! Platform kinematics: the hexapod (Stewart platform), alone or carried by XY rails.
//!
//! | file | job |
//! |---|---|
//! | `hexapod.rs` | geometry, inverse kinematics (lengths) and the Jacobian (length rates) |
//! | `symmetric.rs` | the joints of a three-fold symmetric hexapod |
//! | `guard.rs` | the runtime guard: every published set-point within the strokes, else the last safe command held |
//! | `enclosure.rs` | interval enclosures of one actuator's length and speed over a box |
//! | `interval.rs` | outward-rounded interval arithmetic for the proof |
//! | `workspace.rs` | the proof that a per-DOF box keeps every actuator in its stroke, and the largest such box |
//!
//! The pose convention is the one of docs/hexapod.md: the command's `x, y, z, roll, pitch,
//! yaw` place the platform frame at `p = (x, y, neutral_height_m + z)` with
//! `R = Rz(yaw)·Ry(pitch)·Rx(roll)`; actuator `i` joins base joint `a_i` to platform joint
//! `b_i` and its length is `|p + R·b_i − a_i|`. With rails, the rails carry `x`/`y` (the
//! base frame moves) and the hexapod holds the rest, so its actuators see `x = y = 0`.

mod enclosure;
pub mod guard;
pub mod hexapod;
pub mod interval;
pub mod symmetric;
pub mod workspace;

pub use guard::{ActuatorGuard, HeldCommand};
pub use hexapod::{Actuators, Hexapod, ACTUATORS};
