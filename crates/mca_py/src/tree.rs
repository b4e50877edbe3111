//! `_core.build_tree`, `_core.order_candidates` and `_core.region_neighbours`: the offline
//! tree builder of `mca_core::offline::tree_build`, the candidate order of
//! `mca_core::offline::tree_order` and the walk's adjacency of
//! `mca_core::offline::neighbours`, GIL released.

use mca_core::offline::neighbours::{region_neighbours as neighbours, NeighbourInput};
use mca_core::offline::tree_build::{build_tree as build, TreeInput, TreeParams};
use mca_core::offline::tree_order::{order_candidates as order, OrderInput};
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use crate::errors::{input, to_py};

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
        .map_err(|_| input(format!("{name} must be a C-contiguous array")))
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
        facets: contiguous("build_tree: facets", &facets)?,
        facet_offsets: contiguous("build_tree: facet_offsets", &facet_offsets)?,
        vertices: contiguous("build_tree: vertices", &vertices)?,
        vertex_offsets: contiguous("build_tree: vertex_offsets", &vertex_offsets)?,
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
    let tree = py.detach(|| build(&x, &p)).map_err(to_py)?;
    let n_nodes = tree.children.len() / 2;
    Ok((
        PyArray1::from_vec(py, tree.hyperplanes).reshape([n_nodes, width])?,
        PyArray1::from_vec(py, tree.children).reshape([n_nodes, 2])?,
        PyArray1::from_vec(py, tree.leaf_offsets),
        PyArray1::from_vec(py, tree.leaf_regions),
        PyArray1::from_vec(py, tree.leaf_depths),
    ))
}

/// `(leaf_regions, hits per entry, rejects per facet row)` as numpy arrays.
type OrderArrays<'py> = (
    Bound<'py, PyArray1<u32>>,
    Bound<'py, PyArray1<u64>>,
    Bound<'py, PyArray1<u64>>,
);

/// Each leaf's candidates sorted by the seeded uniform samples they hold first, with the
/// counts: `(leaf_regions, hits per entry, rejects per facet row)`.
#[pyfunction]
#[pyo3(signature = (facets, facet_offsets, theta_min, theta_max, tree_hyperplanes,
    tree_children, leaf_offsets, leaf_regions, *, samples, seed, threads))]
#[allow(clippy::too_many_arguments)] // reason: mirrors the arrays of a table
pub fn order_candidates<'py>(
    py: Python<'py>,
    facets: PyReadonlyArray2<'py, f64>,
    facet_offsets: PyReadonlyArray1<'py, u32>,
    theta_min: PyReadonlyArray1<'py, f64>,
    theta_max: PyReadonlyArray1<'py, f64>,
    tree_hyperplanes: PyReadonlyArray2<'py, f64>,
    tree_children: PyReadonlyArray2<'py, i32>,
    leaf_offsets: PyReadonlyArray1<'py, u32>,
    leaf_regions: PyReadonlyArray1<'py, u32>,
    samples: u64,
    seed: u64,
    threads: usize,
) -> PyResult<OrderArrays<'py>> {
    let width = facets.shape()[1];
    if width < 2 || tree_hyperplanes.shape()[1] != width || tree_children.shape()[1] != 2 {
        return Err(input(format!(
            "order_candidates: facets have {width} columns, tree_hyperplanes {}, \
             tree_children {}: need n + 1, n + 1 and 2, n >= 1",
            tree_hyperplanes.shape()[1],
            tree_children.shape()[1]
        )));
    }
    let what = |name: &str| format!("order_candidates: {name}");
    let x = OrderInput {
        n_theta: width - 1,
        facets: contiguous(&what("facets"), &facets)?,
        facet_offsets: contiguous(&what("facet_offsets"), &facet_offsets)?,
        theta_min: contiguous(&what("theta_min"), &theta_min)?,
        theta_max: contiguous(&what("theta_max"), &theta_max)?,
        hyperplanes: contiguous(&what("tree_hyperplanes"), &tree_hyperplanes)?,
        children: contiguous(&what("tree_children"), &tree_children)?,
        leaf_offsets: contiguous(&what("leaf_offsets"), &leaf_offsets)?,
        leaf_regions: contiguous(&what("leaf_regions"), &leaf_regions)?,
    };
    let samples = u32::try_from(samples)
        .map_err(|_| input(format!("order_candidates: samples {samples} > 2^32 - 1")))?;
    let o = py
        .detach(|| order(&x, samples, seed, threads))
        .map_err(to_py)?;
    Ok((
        PyArray1::from_vec(py, o.leaf_regions),
        PyArray1::from_vec(py, o.hits),
        PyArray1::from_vec(py, o.rejects),
    ))
}

/// `(neighbour_offsets [n_rows + 1], neighbours)` as numpy arrays.
type NeighbourArrays<'py> = (Bound<'py, PyArray1<u32>>, Bound<'py, PyArray1<u32>>);

/// Per facet row, the regions across it (`mca_core::offline::neighbours`).
#[pyfunction]
#[pyo3(signature = (facets, facet_offsets, vertices, vertex_offsets, *, tol, threads))]
pub fn region_neighbours<'py>(
    py: Python<'py>,
    facets: PyReadonlyArray2<'py, f64>,
    facet_offsets: PyReadonlyArray1<'py, u32>,
    vertices: PyReadonlyArray2<'py, f64>,
    vertex_offsets: PyReadonlyArray1<'py, u32>,
    tol: f64,
    threads: usize,
) -> PyResult<NeighbourArrays<'py>> {
    let width = facets.shape()[1];
    if width < 2 || vertices.shape()[1] != width - 1 {
        return Err(input(format!(
            "region_neighbours: facets have {width} columns, vertices {}: need n + 1 and n",
            vertices.shape()[1]
        )));
    }
    let what = |name: &str| format!("region_neighbours: {name}");
    let x = NeighbourInput {
        n_theta: width - 1,
        facets: contiguous(&what("facets"), &facets)?,
        facet_offsets: contiguous(&what("facet_offsets"), &facet_offsets)?,
        vertices: contiguous(&what("vertices"), &vertices)?,
        vertex_offsets: contiguous(&what("vertex_offsets"), &vertex_offsets)?,
    };
    let nb = py.detach(|| neighbours(&x, tol, threads)).map_err(to_py)?;
    Ok((
        PyArray1::from_vec(py, nb.offsets),
        PyArray1::from_vec(py, nb.regions),
    ))
}
