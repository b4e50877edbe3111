//! Shared helpers of the mca_core integration tests: tables, inputs and the limit check.
#![allow(dead_code)] // each test binary uses a subset

use std::path::PathBuf;

use mca_core::config::Limits;
use mca_core::cueing::{Algorithm, Cueing};
use mca_core::sample::col;
use mca_core::table::Table;

/// The resolved default config (Python `Config.to_dict()`), as a table carries it.
pub const DEFAULT_CONFIG: &str = include_str!("../data/default_config.json");

/// A table without MPC axes: enough for `Algorithm::ClassicalWashout`.
pub fn washout_table() -> Table {
    Table {
        format_minor: 0,
        producer: "test".into(),
        config_hash: [0; 32],
        config: serde_json::from_str(DEFAULT_CONFIG).expect("fixture parses"),
        axes: Vec::new(),
    }
}

/// A real table built by `mca build`: `$MCA_TEST_TABLE` if set, else the golden
/// `tests/golden/heave_small.mcat` (heave by 1-DOF MPC, surge/sway washout, yaw off).
pub fn mpc_table() -> Table {
    let path = std::env::var_os("MCA_TEST_TABLE").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/golden/heave_small.mcat"),
        PathBuf::from,
    );
    Table::load(&path).unwrap_or_else(|e| panic!("test table {}: {e}", path.display()))
}

/// Washout cueing of the default config at 1 kHz.
pub fn washout_cueing(supervised: bool) -> Cueing {
    Cueing::new(
        &washout_table(),
        Algorithm::ClassicalWashout,
        1e-3,
        supervised,
    )
    .expect("washout cueing")
}

/// Check one command row (and the acceleration from the previous row's rates) against the
/// limits. Rows hold the state at the tick and the acceleration applied from it.
pub fn check_row(
    row: &[f64; 19],
    prev: Option<&[f64; 19]>,
    l: &Limits,
    dt: f64,
) -> Result<(), String> {
    if let Some(i) = row.iter().position(|x| !x.is_finite()) {
        return Err(format!("column {i} not finite: {row:?}"));
    }
    let lin = [l.surge, l.sway, l.heave];
    let rot = [l.roll, l.pitch, l.yaw];
    let over = |what: &str, v: f64, max: f64| {
        if v.abs() <= max {
            Ok(())
        } else {
            Err(format!("{what} = {v} exceeds {max}"))
        }
    };
    for k in 0..3 {
        over("position", row[col::POS + k], lin[k].pos_max)?;
        over("velocity", row[col::VEL + k], lin[k].vel_max)?;
        over("acceleration", row[col::ACC + k], lin[k].acc_max)?;
        over("angle", row[col::ANGLE + k], rot[k].pos_max)?;
        over("rate", row[col::RATE + k], rot[k].vel_max)?;
        if let Some(p) = prev {
            let acc = (row[col::RATE + k] - p[col::RATE + k]) / dt;
            over(
                "angular acceleration",
                acc,
                rot[k].acc_max * (1.0 + 1e-9) + 1e-9,
            )?;
        }
    }
    Ok(())
}
