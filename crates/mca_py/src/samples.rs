//! Samples and drives from Python values: `[seq, t, ax, ay, az, p, q, r]` lists and
//! `(n, 7)` vehicle arrays, checked with an `InputError` naming what is wrong.

use mca_core::sample::VehicleSample;
use numpy::{PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::errors::input;

/// Parse `[seq, t, ax, ay, az, p, q, r]` into a sample.
pub fn sample_from(values: &[f64]) -> PyResult<VehicleSample> {
    let [seq, t_s, ax, ay, az, p, q, r] = values else {
        return Err(input(format!(
            "a sample is [seq, t, ax, ay, az, p, q, r] (8 values), got {} values",
            values.len()
        )));
    };
    if !(seq.is_finite() && *seq >= 0.0 && seq.fract() == 0.0 && *seq <= 9.007_199_254_740_992e15) {
        return Err(input(format!(
            "sample seq must be a non-negative integer, got {seq}"
        )));
    }
    Ok(VehicleSample {
        seq: *seq as u64,
        t_s: *t_s,
        specific_force_m_s2: [*ax, *ay, *az],
        angular_rate_rad_s: [*p, *q, *r],
    })
}

/// Check a `(n, 7)` C-contiguous vehicle array and copy it into rows.
pub fn vehicle_rows(vehicle: &PyReadonlyArray2<'_, f64>) -> PyResult<Vec<[f64; 7]>> {
    let shape = vehicle.shape();
    if shape.len() != 2 || shape[1] != 7 || shape[0] == 0 {
        return Err(input(format!(
            "vehicle must have shape (n >= 1, 7) [t, ax, ay, az, p, q, r], got {shape:?}"
        )));
    }
    let flat = vehicle
        .as_slice()
        .map_err(|_| input("vehicle must be a C-contiguous float64 array"))?;
    Ok(flat
        .chunks_exact(7)
        .map(|c| {
            let mut row = [0.0; 7];
            row.copy_from_slice(c);
            row
        })
        .collect())
}
