//! Flat float64 rows of the per-tick diagnostics (`TICK_COLUMNS`) and dicts of counters.

use mca_core::config::{DofLimits, Limits};
use mca_core::engine::TickRecord;
use mca_core::sample::Counters;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Names of the per-tick diagnostics row, in order.
pub const TICK_COLUMNS: [&str; 21] = [
    "tick",
    "t_s",
    "deadline_ns",
    "start_ns",
    "end_ns",
    "lateness_us",
    "compute_us",
    "state",
    "input_seq",
    "input_receive_ns",
    "region_surge",
    "region_sway",
    "region_heave",
    "region_yaw",
    "inside_mask",
    "bound_surge",
    "bound_sway",
    "bound_heave",
    "bound_yaw",
    "tilt_bound_surge",
    "tilt_bound_sway",
];

/// Fill `row` (len 21) from one tick record. Time stamps in ns are exact below 2^53 ns (104 days).
pub fn tick_row(rec: &TickRecord, row: &mut [f64]) {
    let info = &rec.info;
    let timing = &rec.timing;
    let inside_mask = info
        .inside
        .iter()
        .enumerate()
        .fold(0u32, |m, (i, &inside)| m | (u32::from(inside) << i));
    let head = [
        info.tick as f64,
        rec.command.row[0],
        timing.deadline_ns as f64,
        timing.start_ns as f64,
        timing.end_ns as f64,
        timing.lateness_ns() as f64 / 1e3,
        timing.compute_ns() as f64 / 1e3,
        f64::from(info.state as u8),
        info.input_seq as f64,
        rec.input_receive_ns as f64,
    ];
    row[..10].copy_from_slice(&head);
    for (i, r) in info.region.iter().enumerate() {
        row[10 + i] = f64::from(*r);
    }
    row[14] = f64::from(inside_mask);
    for (i, b) in info.active_bound.iter().enumerate() {
        row[15 + i] = f64::from(*b);
    }
    for (i, b) in info.tilt_bound.iter().enumerate() {
        row[19 + i] = f64::from(*b);
    }
}

pub fn counters<'py>(py: Python<'py>, c: &Counters) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("accepted", c.accepted)?;
    d.set_item("rejected_nonfinite", c.rejected_nonfinite)?;
    d.set_item("rejected_range", c.rejected_range)?;
    d.set_item("rejected_order", c.rejected_order)?;
    d.set_item("fallback_ticks", c.fallback_ticks)?;
    d.set_item("ticks", c.ticks)?;
    Ok(d)
}

fn dof<'py>(py: Python<'py>, l: &DofLimits, rotational: bool) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let (p, v, a) = if rotational {
        ("angle_rad", "rate_rad_s", "acceleration_rad_s2")
    } else {
        ("position_m", "velocity_m_s", "acceleration_m_s2")
    };
    d.set_item(p, l.pos_max)?;
    d.set_item(v, l.vel_max)?;
    d.set_item(a, l.acc_max)?;
    Ok(d)
}

/// Limits per platform axis, keyed like the config (`position_m`, `angle_rad`, ...).
pub fn limits<'py>(py: Python<'py>, l: &Limits) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("surge", dof(py, &l.surge, false)?)?;
    d.set_item("sway", dof(py, &l.sway, false)?)?;
    d.set_item("heave", dof(py, &l.heave, false)?)?;
    d.set_item("roll", dof(py, &l.roll, true)?)?;
    d.set_item("pitch", dof(py, &l.pitch, true)?)?;
    d.set_item("yaw", dof(py, &l.yaw, true)?)?;
    Ok(d)
}
