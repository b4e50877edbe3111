//! Thin PyO3 bindings of `mca_core`, built by maturin into `mca_server._core`.
//! Type conversion only; the logic lives in the core. Errors are mapped in `errors.rs`.

use pyo3::prelude::*;
use pyo3::types::PyTuple;

mod bounds;
mod cueing;
mod engine;
mod errors;
mod kinematics;
mod link;
mod mcap_log;
mod names;
mod replay;
mod rows;
mod samples;
mod table;
mod tree;

/// `CLOCK_MONOTONIC` in ns (the clock of `time.monotonic_ns()` on Linux).
#[pyfunction]
fn monotonic_ns() -> u64 {
    mca_core::engine::monotonic_ns()
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add(
        "COMMAND_COLUMNS",
        PyTuple::new(m.py(), mca_core::sample::COMMAND_COLUMNS)?,
    )?;
    m.add("TICK_COLUMNS", PyTuple::new(m.py(), rows::TICK_COLUMNS)?)?;
    let arrays = mca_core::table::TABLE_ARRAYS.map(|a| (a.name, a.dtype, a.required));
    m.add("TABLE_ARRAYS", PyTuple::new(m.py(), arrays)?)?;
    m.add_function(wrap_pyfunction!(monotonic_ns, m)?)?;
    m.add_function(wrap_pyfunction!(bounds::axis_bounds, m)?)?;
    m.add_function(wrap_pyfunction!(tree::build_tree, m)?)?;
    m.add_function(wrap_pyfunction!(tree::order_candidates, m)?)?;
    m.add_function(wrap_pyfunction!(tree::region_neighbours, m)?)?;
    m.add_class::<bounds::PyDofBounds>()?;
    m.add_class::<table::PyTable>()?;
    m.add_class::<cueing::PyCueing>()?;
    m.add_class::<engine::PyEngine>()?;
    m.add_class::<kinematics::PyHexapod>()?;
    m.add_class::<link::PyLink>()?;
    m.add_class::<link::PyQuery>()?;
    m.add_function(wrap_pyfunction!(link::encode_platform_command, m)?)?;
    m.add_function(wrap_pyfunction!(link::decode_vehicle_motion, m)?)?;
    m.add_class::<mcap_log::PyMcapLog>()?;
    Ok(())
}
