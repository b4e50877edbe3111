//! Small valid tables and helpers for the tests that corrupt them.

use mca_core::table::Table;
use mca_core::CoreError;
use serde_json::{json, Value};

use super::{assemble, parts, synthetic, AxisArrays, Synth};

pub fn surge() -> AxisArrays {
    synthetic(Synth {
        n_theta: 5,
        n_u: 2,
        depth: 4,
        p_coarse: 0.3,
        gap: 0.0,
        seed: 7,
    })
}

pub fn heave() -> AxisArrays {
    synthetic(Synth {
        n_theta: 3,
        n_u: 1,
        depth: 3,
        p_coarse: 0.3,
        gap: 0.0,
        seed: 8,
    })
}

pub fn err(bytes: &[u8]) -> CoreError {
    match Table::from_bytes(bytes) {
        Ok(_) => panic!("a corrupt file was accepted"),
        Err(e) => e,
    }
}

/// Encode after changing the metadata of axis 0 with `edit`.
pub fn with_axis_meta(ax: &AxisArrays, edit: impl FnOnce(&mut Value)) -> Vec<u8> {
    let mut p = parts(std::slice::from_ref(ax), json!({}));
    edit(&mut p.meta["axes"][0]);
    assemble(&p)
}

pub fn bad_array_msg(e: &CoreError) -> String {
    match e {
        CoreError::BadArray { .. } => e.to_string(),
        other => panic!("expected BadArray, got {other:?}"),
    }
}
