//! `_core.Table`: the Rust reader and point location, for checks against the Python reference.

use std::path::PathBuf;
use std::sync::Arc;

use mca_core::table::{AxisTable, Table};
use mca_core::walk::WalkState;
use numpy::ndarray::Array2;
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::errors::{input, to_py_at, TableError};

/// `(theta_min, theta_max)` as numpy arrays.
type ThetaBox<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// A `.mcat` table loaded and validated by the Rust core.
#[pyclass(module = "mca_server._core", name = "Table", frozen)]
pub struct PyTable {
    pub table: Arc<Table>,
    path: PathBuf,
}

impl PyTable {
    fn axis(&self, name: &str) -> PyResult<&AxisTable> {
        self.table.axis(name).ok_or_else(|| {
            let names: Vec<&str> = self.table.axes.iter().map(|a| a.name.as_str()).collect();
            TableError::new_err(format!(
                "no axis '{name}' in the table (axes: {})",
                names.join(", ")
            ))
        })
    }
}

/// Load a table file with the Rust reader (every check of docs/table-format.md).
pub fn load(path: &std::path::Path) -> PyResult<Table> {
    Table::load(path).map_err(|e| to_py_at(e, path))
}

#[pymethods]
impl PyTable {
    #[new]
    fn new(path: PathBuf) -> PyResult<Self> {
        let table = load(&path)?;
        Ok(PyTable {
            table: Arc::new(table),
            path,
        })
    }

    /// Names of the axes, in file order.
    #[getter]
    fn axes(&self) -> Vec<String> {
        self.table.axes.iter().map(|a| a.name.clone()).collect()
    }

    #[getter]
    fn config_hash(&self) -> String {
        self.table.config_hash_hex()
    }

    #[getter]
    fn producer(&self) -> String {
        self.table.producer.clone()
    }

    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    fn n_regions(&self, axis: &str) -> PyResult<usize> {
        Ok(self.axis(axis)?.n_regions())
    }

    fn n_theta(&self, axis: &str) -> PyResult<usize> {
        Ok(self.axis(axis)?.n_theta)
    }

    fn n_u(&self, axis: &str) -> PyResult<usize> {
        Ok(self.axis(axis)?.n_u)
    }

    /// Exact worst-case hyperplane tests of one query.
    fn max_tests(&self, axis: &str) -> PyResult<u32> {
        Ok(self.axis(axis)?.max_tests)
    }

    /// (theta_min, theta_max) of the parameter box.
    fn theta_box<'py>(&self, py: Python<'py>, axis: &str) -> PyResult<ThetaBox<'py>> {
        let a = self.axis(axis)?;
        Ok((
            PyArray1::from_slice(py, &a.theta_min),
            PyArray1::from_slice(py, &a.theta_max),
        ))
    }

    /// (region, inside, tests) of one parameter vector (no clamping).
    #[pyo3(signature = (axis, theta, sequential = false))]
    fn locate(
        &self,
        axis: &str,
        theta: PyReadonlyArray1<'_, f64>,
        sequential: bool,
    ) -> PyResult<(u32, bool, u32)> {
        let a = self.axis(axis)?;
        let theta = theta_slice(a, theta.as_slice().map_err(|e| input(e.to_string()))?)?;
        let loc = if sequential {
            a.locate_sequential(theta)
        } else {
            a.locate(theta)
        };
        Ok((loc.region, loc.inside, loc.tests))
    }

    /// First move u*(θ) of the located region (the fallback region's law outside). No clamping.
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        axis: &str,
        theta: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let a = self.axis(axis)?;
        let theta = theta_slice(a, theta.as_slice().map_err(|e| input(e.to_string()))?)?;
        let mut u = vec![0.0; a.n_u];
        a.evaluate_into(theta, &mut u);
        Ok(PyArray1::from_vec(py, u))
    }

    /// Evaluate every row of `thetas` (k, n_theta): (u (k, n_u), region (k,), inside (k,),
    /// tests (k,)). GIL released; no clamping.
    fn evaluate_many<'py>(
        &self,
        py: Python<'py>,
        axis: &str,
        thetas: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<ManyArrays<'py>> {
        self.many(py, axis, thetas, false)
    }

    /// Locate every row of `thetas` (k, n_theta) in order as the core's cue does, walking
    /// from the previous row's region on a table with neighbour lists (`walk.rs`; the first
    /// row by the tree): (u (k, n_u), region (k,), inside (k,), tests (k,)). GIL released.
    fn walk_many<'py>(
        &self,
        py: Python<'py>,
        axis: &str,
        thetas: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<ManyArrays<'py>> {
        self.many(py, axis, thetas, true)
    }

    fn __repr__(&self) -> String {
        format!(
            "Table(path={:?}, axes={:?}, config_hash={:?})",
            self.path.display().to_string(),
            self.axes(),
            &self.table.config_hash_hex()[..12]
        )
    }
}

/// The rows of `evaluate_many` / `walk_many`.
type ManyArrays<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<u32>>,
);

impl PyTable {
    /// Every row of `thetas` through the tree (`walk = false`) or the walk of one cue.
    fn many<'py>(
        &self,
        py: Python<'py>,
        axis: &str,
        thetas: PyReadonlyArray2<'py, f64>,
        walk: bool,
    ) -> PyResult<ManyArrays<'py>> {
        let a = self.axis(axis)?;
        let n = a.n_theta;
        let shape = thetas.shape();
        if shape.len() != 2 || shape[1] != n {
            return Err(input(format!(
                "thetas must have shape (k, {n}), got {shape:?}"
            )));
        }
        let k = shape[0];
        let flat = thetas
            .as_slice()
            .map_err(|_| input("thetas must be C-contiguous float64"))?;
        let m = a.n_u;
        let (u, region, inside, tests) = py.detach(|| {
            let mut u = vec![0.0; k * m];
            let mut region = Vec::with_capacity(k);
            let mut inside = Vec::with_capacity(k);
            let mut tests = Vec::with_capacity(k);
            let mut state = WalkState::default();
            for (row, out) in flat.chunks_exact(n).zip(u.chunks_exact_mut(m)) {
                let loc = if walk {
                    a.evaluate_walk(row, &mut state, out)
                } else {
                    a.evaluate_into(row, out)
                };
                region.push(i64::from(loc.region));
                inside.push(loc.inside);
                tests.push(loc.tests);
            }
            (u, region, inside, tests)
        });
        let u = Array2::from_shape_vec((k, m), u).map_err(|e| input(e.to_string()))?;
        Ok((
            PyArray2::from_owned_array(py, u),
            PyArray1::from_vec(py, region),
            PyArray1::from_vec(py, inside),
            PyArray1::from_vec(py, tests),
        ))
    }
}

fn theta_slice<'a>(a: &AxisTable, theta: &'a [f64]) -> PyResult<&'a [f64]> {
    if theta.len() != a.n_theta {
        return Err(input(format!(
            "theta of axis '{}' must have {} values, got {}",
            a.name,
            a.n_theta,
            theta.len()
        )));
    }
    Ok(theta)
}
