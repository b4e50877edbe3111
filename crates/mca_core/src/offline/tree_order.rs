//! Offline: the order in which each leaf lists its candidate regions, and how often each
//! facet rejects a query, from seeded θ uniform in the parameter box. Called by the Python
//! builder (`mca_server.offline.tree.order_for_queries`) through the bindings; nothing here runs
//! online.
//!
//! The online scan (`locate.rs`) stops a leaf at its first candidate containing θ, so a leaf
//! should list first the candidate that holds the most queries. Each sample descends the
//! tree as `locate` does (left iff `h·θ ≤ c`); the candidate of its leaf whose every facet
//! has `a·θ − c ≤ INSIDE_TOL` gets a hit (the regions partition the feasible set, so which
//! one does not depend on the order). Each leaf's candidates are sorted by hits, most first
//! (stable: ties keep the given order). Then, in that order, each sample counts for every
//! candidate scanned before its own the facets that reject it: the facets the online scan
//! meets, for the builder to list the most rejecting first.
//!
//! The samples are grouped by leaf (a counting sort) and each leaf is done on its own, so
//! its rows stay in cache. Deterministic: sample k's coordinates are draws `k·n … k·n + n −
//! 1` of one SplitMix64 stream and the counts are integers, so the result is the same for
//! any number of threads and on every machine. Two million samples cost ~1.3 s on one core
//! (the default surge tree), so the builder can give every leaf 64 of them even when a leaf
//! holds 1/30 000 of the box.

use std::sync::atomic::{AtomicUsize, Ordering};

use super::splitmix::uniform_at;
use super::tree_build::offsets_rise as rises;
use crate::locate::{AnyTheta, Theta, INSIDE_TOL};
use crate::CoreError;

/// The tree and regions whose candidates are ordered (row-major slices, as stored).
#[derive(Clone, Copy, Debug)]
pub struct OrderInput<'a> {
    /// Parameters per point, n.
    pub n_theta: usize,
    /// Facet rows `[a_0 … a_{n-1}, c]` (`a·θ ≤ c`) of all regions, region after region.
    pub facets: &'a [f64],
    /// Region r's facets are rows `facet_offsets[r] .. facet_offsets[r + 1]`.
    pub facet_offsets: &'a [u32],
    /// Lower corner of the box the samples are drawn in.
    pub theta_min: &'a [f64],
    /// Upper corner of that box.
    pub theta_max: &'a [f64],
    /// `[n_nodes, n + 1]`: node k goes left iff `h·θ ≤ c`.
    pub hyperplanes: &'a [f64],
    /// `[n_nodes, 2]`: child node index, or `−j − 1` for leaf j.
    pub children: &'a [i32],
    /// `[n_leaves + 1]`.
    pub leaf_offsets: &'a [u32],
    /// The candidates of every leaf, in the order to start from.
    pub leaf_regions: &'a [u32],
}

/// The ordered candidates and the counts they come from.
#[derive(Clone, Debug, PartialEq)]
pub struct CandidateOrder {
    /// `leaf_regions` with each leaf's candidates sorted by hits, most first.
    pub leaf_regions: Vec<u32>,
    /// Per entry of the new `leaf_regions`: the samples it held first.
    pub hits: Vec<u64>,
    /// Per facet row: the samples it rejected while its region was scanned (in the new order,
    /// before the sample's own region).
    pub rejects: Vec<u64>,
}

/// Order the candidates of `x`'s leaves from `samples` seeded uniform points, counted on up
/// to `threads` threads (the result does not depend on it); an error names what is
/// malformed in the input.
pub fn order_candidates(
    x: &OrderInput<'_>,
    samples: u32,
    seed: u64,
    threads: usize,
) -> Result<CandidateOrder, CoreError> {
    check(x)?;
    let threads = threads.clamp(1, 64);
    let leaves = leaves_of_samples(x, samples, seed, threads)?;
    let (starts, by_leaf) = group_by_leaf(&leaves, x.leaf_offsets.len() - 1);
    drop(leaves);
    let mut out = CandidateOrder {
        leaf_regions: x.leaf_regions.to_vec(),
        hits: vec![0; x.leaf_regions.len()],
        rejects: vec![0; x.facets.len() / (x.n_theta + 1)],
    };
    for leaf in order_leaves(x, seed, threads, &starts, &by_leaf)? {
        let lo = x.leaf_offsets[leaf.leaf] as usize;
        for (k, (r, h)) in leaf.regions.into_iter().zip(leaf.hits).enumerate() {
            out.leaf_regions[lo + k] = r;
            out.hits[lo + k] = h;
        }
        for (f, c) in leaf.rejects {
            out.rejects[f] += c;
        }
    }
    Ok(out)
}

/// The leaf of every sample, in parallel over the samples.
fn leaves_of_samples(
    x: &OrderInput<'_>,
    samples: u32,
    seed: u64,
    threads: usize,
) -> Result<Vec<u32>, CoreError> {
    let chunk = (samples as usize).div_ceil(threads).max(1);
    let mut leaves = vec![0u32; samples as usize];
    let cycles: Vec<usize> = std::thread::scope(|s| {
        let workers = leaves.chunks_mut(chunk).enumerate().map(|(t, out)| {
            s.spawn(move || {
                let mut theta = vec![0.0; x.n_theta];
                let mut cycles = 0;
                for (i, leaf) in out.iter_mut().enumerate() {
                    sample(x, seed, (t * chunk + i) as u64, &mut theta);
                    match leaf_of(x, &theta) {
                        Some(j) => *leaf = j as u32,
                        None => cycles += 1,
                    }
                }
                cycles
            })
        });
        join_all(workers.collect())
    })?;
    if cycles.iter().sum::<usize>() > 0 {
        return Err(CoreError::BadArgument(
            "order_candidates: the tree has a cycle (a descent visited more nodes than exist)"
                .into(),
        ));
    }
    Ok(leaves)
}

/// The samples grouped by leaf (a counting sort: ascending sample index within a leaf):
/// leaf j's samples are `by_leaf[starts[j]..starts[j + 1]]`.
fn group_by_leaf(leaves: &[u32], n_leaves: usize) -> (Vec<usize>, Vec<u32>) {
    let mut starts = vec![0usize; n_leaves + 1];
    for &j in leaves {
        starts[j as usize + 1] += 1;
    }
    for j in 0..n_leaves {
        starts[j + 1] += starts[j];
    }
    let mut by_leaf = vec![0u32; leaves.len()];
    let mut next = starts.clone();
    for (k, &j) in leaves.iter().enumerate() {
        by_leaf[next[j as usize]] = k as u32;
        next[j as usize] += 1;
    }
    (starts, by_leaf)
}

/// Every leaf ordered on its own, blocks of leaves handed out to `threads` workers (a leaf's
/// result does not depend on which worker does it).
fn order_leaves(
    x: &OrderInput<'_>,
    seed: u64,
    threads: usize,
    starts: &[usize],
    by_leaf: &[u32],
) -> Result<Vec<LeafOrder>, CoreError> {
    let n_leaves = starts.len() - 1;
    let next_block = AtomicUsize::new(0);
    let done: Vec<Vec<LeafOrder>> = std::thread::scope(|s| {
        let workers = (0..threads).map(|_| {
            let next_block = &next_block;
            s.spawn(move || {
                let mut done = Vec::new();
                loop {
                    let lo = next_block.fetch_add(LEAF_BLOCK, Ordering::Relaxed);
                    if lo >= n_leaves {
                        return done;
                    }
                    for j in lo..(lo + LEAF_BLOCK).min(n_leaves) {
                        done.push(order_leaf(x, seed, j, &by_leaf[starts[j]..starts[j + 1]]));
                    }
                }
            })
        });
        join_all(workers.collect())
    })?;
    Ok(done.into_iter().flatten().collect())
}

/// Leaves a worker takes at a time.
const LEAF_BLOCK: usize = 256;

/// The results of scoped workers, in spawn order; an error if one panicked.
fn join_all<T>(workers: Vec<std::thread::ScopedJoinHandle<'_, T>>) -> Result<Vec<T>, CoreError> {
    workers
        .into_iter()
        .map(|w| w.join())
        .collect::<Result<_, _>>()
        .map_err(|_| CoreError::WorkerPanic("an order_candidates worker thread"))
}

/// One leaf's new candidate order, its hits, and the rejects its samples counted.
struct LeafOrder {
    leaf: usize,
    regions: Vec<u32>,
    hits: Vec<u64>,
    rejects: Vec<(usize, u64)>,
}

/// Leaf `j` ordered from its samples `ks`: hits first (the regions partition the feasible
/// set, so the region holding a sample does not depend on the order), then the rejects of
/// the candidates scanned before it in the new order, as the online scan will meet them.
fn order_leaf(x: &OrderInput<'_>, seed: u64, j: usize, ks: &[u32]) -> LeafOrder {
    let n = x.n_theta;
    let (lo, hi) = (x.leaf_offsets[j] as usize, x.leaf_offsets[j + 1] as usize);
    let given = &x.leaf_regions[lo..hi];
    let mut thetas = vec![0.0; ks.len() * n];
    for (&k, theta) in ks.iter().zip(thetas.chunks_exact_mut(n)) {
        sample(x, seed, u64::from(k), theta);
    }
    // Hits, scanning in the order of the hits so far (kept sorted as they come): the same
    // counts as any order, found sooner. `held[s]`: the entry holding sample s (or none).
    let mut hits = vec![0u64; given.len()];
    let mut scan: Vec<usize> = (0..given.len()).collect();
    let mut held = vec![usize::MAX; ks.len()];
    for (theta, held) in thetas.chunks_exact(n).zip(&mut held) {
        let found = scan
            .iter()
            .position(|&e| violated(x, given[e], theta).next().is_none());
        if let Some(mut p) = found {
            *held = scan[p];
            hits[scan[p]] += 1;
            while p > 0 && hits[scan[p - 1]] < hits[scan[p]] {
                scan.swap(p - 1, p);
                p -= 1;
            }
        }
    }
    let mut order: Vec<usize> = (0..given.len()).collect();
    order.sort_by_key(|&e| std::cmp::Reverse(hits[e])); // stable: ties keep the given order
    let regions: Vec<u32> = order.iter().map(|&e| given[e]).collect();
    // Rejects per facet of the leaf's candidates (`local`, candidate after candidate in the
    // new order): every facet violated by a sample in the candidates before its own.
    let first_facet: Vec<usize> = regions
        .iter()
        .map(|&r| x.facet_offsets[r as usize] as usize)
        .collect();
    let mut local_from = vec![0usize; regions.len() + 1];
    for (p, &r) in regions.iter().enumerate() {
        let count = x.facet_offsets[r as usize + 1] - x.facet_offsets[r as usize];
        local_from[p + 1] = local_from[p] + count as usize;
    }
    let mut local = vec![0u64; local_from[regions.len()]];
    for (theta, &own) in thetas.chunks_exact(n).zip(&held) {
        for (p, (&e, &r)) in order.iter().zip(&regions).enumerate() {
            if e == own {
                break;
            }
            for f in violated(x, r, theta) {
                local[local_from[p] + f - first_facet[p]] += 1;
            }
        }
    }
    let mut rejects = Vec::new();
    for (p, &f0) in first_facet.iter().enumerate() {
        for (i, &c) in local[local_from[p]..local_from[p + 1]].iter().enumerate() {
            if c > 0 {
                rejects.push((f0 + i, c));
            }
        }
    }
    LeafOrder {
        leaf: j,
        hits: order.iter().map(|&e| hits[e]).collect(),
        regions,
        rejects,
    }
}

/// The facet rows of region `r` with `a·θ − c > INSIDE_TOL`.
fn violated<'a>(
    x: &'a OrderInput<'_>,
    r: u32,
    theta: &'a [f64],
) -> impl Iterator<Item = usize> + 'a {
    let w = x.n_theta + 1;
    let r = r as usize;
    (x.facet_offsets[r] as usize..x.facet_offsets[r + 1] as usize).filter(move |&f| {
        let row = &x.facets[f * w..(f + 1) * w];
        AnyTheta(theta).dot(row) - row[w - 1] > INSIDE_TOL
    })
}

/// Sample `k`: draws `k·n … k·n + n − 1` of the seeded stream, scaled into the box.
fn sample(x: &OrderInput<'_>, seed: u64, k: u64, theta: &mut [f64]) {
    let n = x.n_theta as u64;
    for (i, t) in theta.iter_mut().enumerate() {
        let u = uniform_at(seed, k * n + i as u64);
        *t = x.theta_min[i] + u * (x.theta_max[i] - x.theta_min[i]);
    }
}

/// The leaf of θ (the descent of `locate`); `None` after more steps than nodes (a cycle).
fn leaf_of(x: &OrderInput<'_>, theta: &[f64]) -> Option<usize> {
    let n = x.n_theta;
    let w = n + 1;
    let n_nodes = x.children.len() / 2;
    if n_nodes == 0 {
        return Some(0);
    }
    let mut k = 0usize;
    for _ in 0..n_nodes {
        let row = &x.hyperplanes[k * w..(k + 1) * w];
        let child = x.children[2 * k + usize::from(AnyTheta(theta).dot(row) > row[n])];
        if child < 0 {
            return Some((-(i64::from(child)) - 1) as usize);
        }
        k = child as usize;
    }
    None
}

fn check(x: &OrderInput<'_>) -> Result<(), CoreError> {
    let bad = |why: String| Err(CoreError::BadArgument(format!("order_candidates: {why}")));
    let n = x.n_theta;
    let w = n + 1;
    if n == 0 {
        return bad("n_theta must be at least 1".into());
    }
    if x.facets.len() % w != 0 || x.hyperplanes.len() % w != 0 {
        return bad(format!(
            "facets and tree hyperplanes must have n_theta + 1 = {w} columns"
        ));
    }
    if x.theta_min.len() != n || x.theta_max.len() != n {
        return bad(format!(
            "theta_min and theta_max must have n_theta = {n} entries"
        ));
    }
    if !x
        .theta_min
        .iter()
        .zip(x.theta_max)
        .all(|(lo, hi)| lo.is_finite() && hi.is_finite() && lo <= hi)
    {
        return bad("the box must be finite with theta_min <= theta_max".into());
    }
    if !x.facets.iter().chain(x.hyperplanes).all(|v| v.is_finite()) {
        return bad("facets and tree hyperplanes must be finite".into());
    }
    if x.facet_offsets.len() < 2 || !rises(x.facet_offsets, x.facets.len() / w) {
        return bad(format!(
            "facet_offsets must rise from 0 to {} (the facet rows given)",
            x.facets.len() / w
        ));
    }
    let n_nodes = x.hyperplanes.len() / w;
    let n_leaves = x.leaf_offsets.len().saturating_sub(1);
    if x.children.len() != 2 * n_nodes || n_leaves != n_nodes + 1 {
        return bad(format!(
            "a tree of {n_nodes} nodes needs {} children and {} leaf offsets, got {} and {}",
            2 * n_nodes,
            n_nodes + 2,
            x.children.len(),
            x.leaf_offsets.len()
        ));
    }
    if let Some(c) = x.children.iter().find(|&&c| {
        !(c >= 0 && (c as usize) < n_nodes || c < 0 && (-(i64::from(c)) - 1) < n_leaves as i64)
    }) {
        return bad(format!(
            "child {c} names neither one of the {n_nodes} nodes nor one of the {n_leaves} leaves"
        ));
    }
    if !rises(x.leaf_offsets, x.leaf_regions.len()) {
        return bad(format!(
            "leaf_offsets must rise from 0 to {} (the leaf entries given)",
            x.leaf_regions.len()
        ));
    }
    let n_regions = x.facet_offsets.len() - 1;
    if let Some(r) = x.leaf_regions.iter().find(|&&r| r as usize >= n_regions) {
        return bad(format!(
            "leaf region {r} is not one of the {n_regions} regions"
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests;
