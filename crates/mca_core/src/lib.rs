//! Online half of the explicit-MPC motion cueing algorithm.
//!
//! Pure Rust, no Python: loads a region table written by `mca build`, locates the region of
//! the current parameter vector, evaluates its affine law and applies the saturation and
//! braking logic of the seed paper (section II.C). A newcomer finds each piece by its file:
//!
//! | module | job |
//! |---|---|
//! | `table/` | load and validate `.mcat` files (docs/table-format.md); the array schema |
//! | `index.rs` | the search index a table derives at load for the point location |
//! | `locate.rs` | point location (tree descent) + affine law + fallback |
//! | `walk.rs` | point location by walking from the last tick's region (tables with neighbours) |
//! | `config.rs` | the online configuration carried in the table |
//! | `braking.rs` | the seed's braking laws (table 2, eq. 14) |
//! | `saturation.rs` | the bounds the command is clamped by |
//! | `platform.rs` | the double-integrator platform model |
//! | `washout.rs` | the classical washout baseline (Table 1) |
//! | `supervisor.rs` | idle / engaging / running / parking / fault |
//! | `transition.rs` | the park and engage laws below perception (used by `cueing/`) |
//! | `sample.rs` | vehicle samples, their validation, the command row, tick diagnostics |
//! | `cueing/` | one tick of all axes ([`cueing::Cueing`]) |
//! | `step.rs` | one tick in order: requests → inputs → tick (engine, drive, replay) |
//! | `drive.rs` | offline cueing of a whole recorded drive |
//! | `engine/` | the real-time tick thread and its lock-free hand-over |
//! | `kinematics/` | hexapod inverse kinematics and the workspace proof (docs/hexapod.md) |
//! | `offline/` | build time only: the point-location tree and the candidate order |
//! | `error.rs` | [`CoreError`], one variant per failure |
//!
//! Dependencies run one way: `index` ← `table` ← `locate` ← `cueing` ← `step` ←
//! {`drive`, `engine`}; `offline` uses `locate`'s dot product; nothing online uses `offline`;
//! `kinematics` stands alone (it uses only `error`).

pub mod braking;
pub mod config;
pub mod cueing;
pub mod drive;
pub mod engine;
pub mod error;
pub mod index;
pub mod kinematics;
pub mod locate;
pub mod offline;
pub mod platform;
pub mod sample;
pub mod saturation;
pub mod step;
pub mod supervisor;
pub mod table;
#[cfg(test)]
mod test_tables;
pub mod transition;
pub mod walk;
pub mod washout;

pub use error::CoreError;
