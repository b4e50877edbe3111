//! `_core.build_tree`: the offline tree builder of `mca_core::tree_build`, GIL released.

use mca_core::tree_build::{build_tree as build, TreeInput, TreeParams};
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use crate::errors::input;

/// `(tree_hyperplanes [n_nodes, n+1], tree_children [n_nodes, 2] int32, leaf_offsets,
/// leaf_regions, leaf_depths)` as numpy arrays.
type TreeArrays<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<i32>>,
    Bound<'py, PyArray1<u32>>,
    Bound<'py, PyArray1<u32>>,
    Bound<'py, PyArray1<u32>>,
);

fn contiguous<'a, T: numpy::Element>(
    name: &str,
    a: &'a numpy::PyReadonlyArray<'_, T, impl numpy::ndarray::Dimension>,
) -> PyResult<&'a [T]> {
    a.as_slice()
        .map_err(|_| input(format!("build_tree: {name} must be a C-contiguous array")))
}

/// Build the point-location tree of regions given as stacked facet rows and vertices.
#[pyfunction]
#[pyo3(signature = (facets, facet_offsets, vertices, vertex_offsets, *, candidates, seed,
    max_depth, min_split, dup_limit, big_node, big_dup_limit))]
#[allow(clippy::too_many_arguments)] // reason: mirrors the keyword arguments of the Python API
pub fn build_tree<'py>(
    py: Python<'py>,
    facets: PyReadonlyArray2<'py, f64>,
    facet_offsets: PyReadonlyArray1<'py, u32>,
    vertices: PyReadonlyArray2<'py, f64>,
    vertex_offsets: PyReadonlyArray1<'py, u32>,
    candidates: usize,
    seed: u64,
    max_depth: usize,
    min_split: usize,
    dup_limit: f64,
    big_node: usize,
    big_dup_limit: f64,
) -> PyResult<TreeArrays<'py>> {
    let width = facets.shape()[1];
    if width < 2 || vertices.shape()[1] != width - 1 {
        return Err(input(format!(
            "build_tree: facets have {width} columns, vertices {}: need n + 1 and n, n >= 1",
            vertices.shape()[1]
        )));
    }
    let x = TreeInput {
        n_theta: width - 1,
        facets: contiguous("facets", &facets)?,
        facet_offsets: contiguous("facet_offsets", &facet_offsets)?,
        vertices: contiguous("vertices", &vertices)?,
        vertex_offsets: contiguous("vertex_offsets", &vertex_offsets)?,
    };
    let p = TreeParams {
        candidates,
        seed,
        max_depth,
        min_split,
        dup_limit,
        big_node,
        big_dup_limit,
    };
    let tree = py
        .detach(|| build(&x, &p))
        .map_err(|e| input(e.to_string()))?;
    let n_nodes = tree.children.len() / 2;
    Ok((
        PyArray1::from_vec(py, tree.hyperplanes).reshape([n_nodes, width])?,
        PyArray1::from_vec(py, tree.children).reshape([n_nodes, 2])?,
        PyArray1::from_vec(py, tree.leaf_offsets),
        PyArray1::from_vec(py, tree.leaf_regions),
        PyArray1::from_vec(py, tree.leaf_depths),
    ))
}
