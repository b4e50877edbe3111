//! Online half of the explicit-MPC motion cueing algorithm.
//!
//! Pure Rust, no Python: loads a region table written by `mca build`, locates the region of
//! the current parameter vector, evaluates its affine law and applies the saturation and
//! braking logic of the seed paper (section II.C). A newcomer finds each piece by its file:
//!
//! | file | job |
//! |---|---|
//! | `table.rs` | load and validate `.mcat` files (docs/table-format.md) |
//! | `locate.rs` | point location (tree descent) + affine law + fallback |
//! | `config.rs` | the online configuration carried in the table |
//! | `braking.rs` | the seed's braking laws (table 2, eq. 14) |
//! | `saturation.rs` | the bounds the command is clamped by |
//! | `platform.rs` | the double-integrator platform model |
//! | `washout.rs` | the classical washout baseline (Table 1) |
//! | `supervisor.rs` | idle / engaging / running / parking / fault |
//! | `cueing.rs` | one tick of all axes |
//! | `engine.rs` | the real-time tick thread |
//! | `tree_build.rs` | offline: the point-location tree the builder stores |
//! | `tree_order.rs` | offline: each leaf's candidates in the order queries need them |

pub mod braking;
pub mod config;
pub mod cueing;
pub mod drive;
pub mod engine;
pub mod error;
pub mod index;
pub mod locate;
pub mod offline;
pub mod platform;
pub mod sample;
pub mod saturation;
pub mod step;
pub mod supervisor;
pub mod table;
pub mod washout;

pub use error::CoreError;
