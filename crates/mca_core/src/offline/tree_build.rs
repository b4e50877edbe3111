//! Offline: the point-location tree over the regions' facet hyperplanes (after Tøndel et
//! al., 2003). Called by the Python builder (`mca_server.offline.tree.build_tree`) through the
//! bindings; nothing here runs online. Deterministic: the same input and parameters give the
//! same tree on every machine (own seeded generator, fixed summation order).
//!
//! At each node, from a seeded sample of the facet hyperplanes of the node's regions, the
//! one that best balances the regions on its two sides is taken (minimise the larger side,
//! then the total). Candidates are scored on a few vertices per region (the extremes along
//! random directions); the best [`EXACT_CANDIDATES`] are then scored exactly over all
//! vertices: a region is listed left of `h·θ ≤ c` if `min_v h·v < c − SIDE_TOL` and right
//! if `max_v h·v > c + SIDE_TOL` (both if neither: it lies within `SIDE_TOL` of the
//! hyperplane), so a region is in every leaf whose cell it intersects by more than
//! `SIDE_TOL`. A region without vertices (qhull failed) is listed on both sides.
//!
//! A split is accepted only if both sides shrink and together list at most `dup_limit` times
//! the node's regions (`big_dup_limit` for nodes of more than `big_node` regions: there the
//! regions are slivers that every hyperplane crosses, and a deeper tree is worth the copies);
//! nodes of fewer than `min_split` regions, and nodes at `max_depth`, are leaves.

use super::splitmix::SplitMix64;
use crate::CoreError;

/// Vertices per region used to score candidate hyperplanes (the extremes along half as
/// many random directions).
pub const SCORE_VERTICES: usize = 8;
/// Best-scored candidates whose exact split is computed.
pub const EXACT_CANDIDATES: usize = 6;
/// Side-test margin (physical, unit-norm rows); below `locate::INSIDE_TOL`.
pub const SIDE_TOL: f64 = 5e-10;

/// The regions as the tree builder sees them (row-major slices).
#[derive(Clone, Copy, Debug)]
pub struct TreeInput<'a> {
    /// Parameters per point, n.
    pub n_theta: usize,
    /// Facet rows `[a_0 … a_{n-1}, c]` (`a·θ ≤ c`) of all regions, region after region.
    pub facets: &'a [f64],
    /// Region r's facets are rows `facet_offsets[r] .. facet_offsets[r + 1]`.
    pub facet_offsets: &'a [u32],
    /// Vertex rows (n entries each) of all regions, region after region.
    pub vertices: &'a [f64],
    /// Region r's vertices are rows `vertex_offsets[r] .. vertex_offsets[r + 1]` (none:
    /// listed on both sides of every split).
    pub vertex_offsets: &'a [u32],
}

/// How the tree is grown.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TreeParams {
    /// Facet hyperplanes sampled per node (all when the node has fewer).
    pub candidates: usize,
    /// Seed of the sampling.
    pub seed: u64,
    /// Deepest node.
    pub max_depth: usize,
    /// Nodes of fewer regions are leaves.
    pub min_split: usize,
    /// A split may list at most this times the node's regions on its two sides ...
    pub dup_limit: f64,
    /// ... or `big_dup_limit` times for a node of more than `big_node` regions.
    pub big_node: usize,
    /// See `big_node`.
    pub big_dup_limit: f64,
}

/// The tree as flat arrays (docs/table-format.md), plus each leaf's depth.
#[derive(Clone, Debug, PartialEq)]
pub struct BuiltTree {
    /// `[n_nodes, n + 1]`: node k goes left iff `h·θ ≤ c`.
    pub hyperplanes: Vec<f64>,
    /// `[n_nodes, 2]`: child node index, or `−j − 1` for leaf j.
    pub children: Vec<i32>,
    /// `[n_leaves + 1]`: leaf j lists `leaf_regions[leaf_offsets[j] .. leaf_offsets[j + 1]]`.
    pub leaf_offsets: Vec<u32>,
    /// The candidate regions of every leaf, ascending within a leaf.
    pub leaf_regions: Vec<u32>,
    /// Per leaf, the hyperplane tests from the root to it.
    pub leaf_depths: Vec<u32>,
}

/// Build the tree of `input`'s regions; an error names what is malformed in the input.
pub fn build_tree(input: &TreeInput<'_>, params: &TreeParams) -> Result<BuiltTree, CoreError> {
    check(input, params)?;
    Builder::new(input, params).run()
}

fn check(x: &TreeInput<'_>, p: &TreeParams) -> Result<(), CoreError> {
    let bad = |why: String| Err(CoreError::BadArgument(format!("build_tree: {why}")));
    let n = x.n_theta;
    if n == 0 {
        return bad("n_theta must be at least 1".into());
    }
    if x.facets.len() % (n + 1) != 0 || x.vertices.len() % n != 0 {
        return bad(format!(
            "facets must have n_theta + 1 = {} and vertices n_theta = {n} columns",
            n + 1
        ));
    }
    if x.facet_offsets.len() < 2 {
        return bad("no regions".into());
    }
    if x.vertex_offsets.len() != x.facet_offsets.len() {
        return bad(format!(
            "vertex_offsets has {} entries, facet_offsets {}: one per region plus one each",
            x.vertex_offsets.len(),
            x.facet_offsets.len()
        ));
    }
    for (name, o, rows) in [
        ("facet_offsets", x.facet_offsets, x.facets.len() / (n + 1)),
        ("vertex_offsets", x.vertex_offsets, x.vertices.len() / n),
    ] {
        if !offsets_rise(o, rows) {
            return bad(format!(
                "{name} must rise from 0 to {rows} (the rows given)"
            ));
        }
    }
    if !x.facets.iter().chain(x.vertices).all(|v| v.is_finite()) {
        return bad("facets and vertices must be finite".into());
    }
    if p.candidates == 0 || p.min_split < 2 {
        return bad("candidates must be at least 1 and min_split at least 2".into());
    }
    if !(p.dup_limit >= 1.0 && p.big_dup_limit >= 1.0) {
        return bad("dup_limit and big_dup_limit must be at least 1".into());
    }
    Ok(())
}

/// Whether `offsets` rise from 0 to `rows` (one range per item, none negative).
pub(crate) fn offsets_rise(offsets: &[u32], rows: usize) -> bool {
    offsets.first() == Some(&0)
        && offsets.last().map(|&l| l as usize) == Some(rows)
        && offsets.windows(2).all(|w| w[0] <= w[1])
}

/// A node waiting to be built: its regions, depth, and where its code goes.
struct Pending {
    regions: Vec<u32>,
    depth: usize,
    parent: Option<(usize, usize)>,
}

/// Counts of one candidate hyperplane: regions listed left, right.
#[derive(Clone, Copy)]
struct Sides {
    left: u32,
    right: u32,
}

impl Sides {
    fn worst(self) -> u32 {
        self.left.max(self.right)
    }

    /// Lower is better: the larger side first, then the total.
    fn score(self, n_here: usize) -> u64 {
        u64::from(self.worst()) * (2 * n_here as u64 + 1) + u64::from(self.left + self.right)
    }
}

struct Builder<'a> {
    x: &'a TreeInput<'a>,
    p: &'a TreeParams,
    w: usize,
    rng: SplitMix64,
    /// Per region, `[n][SCORE_VERTICES]` (dimension-major, so a projection is a vector op).
    score_vertices: Vec<f64>,
    out: BuiltTree,
}

impl<'a> Builder<'a> {
    fn new(x: &'a TreeInput<'a>, p: &'a TreeParams) -> Self {
        let n = x.n_theta;
        let mut rng = SplitMix64(p.seed);
        let dirs: Vec<f64> = (0..n * SCORE_VERTICES / 2)
            .map(|_| rng.uniform() * 2.0 - 1.0)
            .collect();
        let n_regions = x.facet_offsets.len() - 1;
        let mut score_vertices = vec![0.0; n_regions * n * SCORE_VERTICES];
        for r in 0..n_regions {
            let verts = vertex_rows(x, r);
            if verts.is_empty() {
                continue;
            }
            let out = &mut score_vertices[r * n * SCORE_VERTICES..(r + 1) * n * SCORE_VERTICES];
            for d in 0..SCORE_VERTICES / 2 {
                let dir = &dirs[d * n..(d + 1) * n];
                // the first vertex of least and of greatest projection on `dir`
                let (mut lo, mut hi) = ((f64::INFINITY, 0), (f64::NEG_INFINITY, 0));
                for (i, v) in verts.chunks_exact(n).enumerate() {
                    let p = dot(dir, v);
                    if p < lo.0 {
                        lo = (p, i);
                    }
                    if p > hi.0 {
                        hi = (p, i);
                    }
                }
                for (slot, (_, pick)) in [(d, lo), (d + SCORE_VERTICES / 2, hi)] {
                    for i in 0..n {
                        out[i * SCORE_VERTICES + slot] = verts[pick * n + i];
                    }
                }
            }
        }
        Builder {
            x,
            p,
            w: n + 1,
            rng,
            score_vertices,
            out: BuiltTree {
                hyperplanes: Vec::new(),
                children: Vec::new(),
                leaf_offsets: vec![0],
                leaf_regions: Vec::new(),
                leaf_depths: Vec::new(),
            },
        }
    }

    fn run(mut self) -> Result<BuiltTree, CoreError> {
        let n_regions = (self.x.facet_offsets.len() - 1) as u32;
        let mut stack = vec![Pending {
            regions: (0..n_regions).collect(),
            depth: 0,
            parent: None,
        }];
        while let Some(node) = stack.pop() {
            let split = if node.regions.len() >= self.p.min_split && node.depth < self.p.max_depth {
                self.best_split(&node.regions)
            } else {
                None
            };
            let code = match split {
                None => {
                    let leaf = self.out.leaf_depths.len();
                    self.out.leaf_regions.extend_from_slice(&node.regions);
                    self.out
                        .leaf_offsets
                        .push(to_u32(self.out.leaf_regions.len())?);
                    self.out.leaf_depths.push(node.depth as u32);
                    -i32::try_from(leaf).map_err(|_| too_big())? - 1
                }
                Some((row, left, right)) => {
                    let k = self.out.children.len() / 2;
                    self.out.hyperplanes.extend_from_slice(&row);
                    self.out.children.extend_from_slice(&[0, 0]);
                    // right first so that the left subtree is numbered first
                    for (side, regions) in [(1, right), (0, left)] {
                        stack.push(Pending {
                            regions,
                            depth: node.depth + 1,
                            parent: Some((k, side)),
                        });
                    }
                    i32::try_from(k).map_err(|_| too_big())?
                }
            };
            if let Some((k, side)) = node.parent {
                self.out.children[2 * k + side] = code;
            }
        }
        Ok(self.out)
    }

    /// The accepted split of `regs` (hyperplane row, left regions, right regions), if any.
    fn best_split(&mut self, regs: &[u32]) -> Option<(Vec<f64>, Vec<u32>, Vec<u32>)> {
        let (n, w) = (self.x.n_theta, self.w);
        let n_here = regs.len();
        let mut pool: Vec<u32> = regs
            .iter()
            .flat_map(|&r| self.x.facet_offsets[r as usize]..self.x.facet_offsets[r as usize + 1])
            .collect();
        if pool.len() > self.p.candidates {
            // partial Fisher–Yates: a seeded sample without replacement, in sampled order
            for i in 0..self.p.candidates {
                let j = i + self.rng.below(pool.len() - i);
                pool.swap(i, j);
            }
            pool.truncate(self.p.candidates);
        }
        let rows: Vec<f64> = pool
            .iter()
            .flat_map(|&f| &self.x.facets[f as usize * w..(f as usize + 1) * w])
            .copied()
            .collect();
        let approx = self.count_sides(regs, &rows, |b, r, h| b.score_extent(r, h));
        let mut order: Vec<usize> = (0..pool.len()).collect();
        order.sort_by_key(|&k| approx[k].score(n_here)); // stable: ties keep sampled order
        order.truncate(EXACT_CANDIDATES);
        let top: Vec<f64> = order
            .iter()
            .flat_map(|&k| &rows[k * w..(k + 1) * w])
            .copied()
            .collect();
        let exact = self.count_sides(regs, &top, |b, r, h| b.exact_extent(r, h));
        let best = (0..exact.len()).min_by_key(|&k| exact[k].score(n_here))?;
        let s = exact[best];
        let limit = if n_here > self.p.big_node {
            self.p.big_dup_limit
        } else {
            self.p.dup_limit
        };
        // progress: both sides smaller and bounded duplication (else the tree can grow
        // exponentially when every split only peels one region off)
        if s.worst() as usize >= n_here || f64::from(s.left + s.right) > limit * n_here as f64 {
            return None;
        }
        let row = top[best * w..(best + 1) * w].to_vec();
        let (mut left, mut right) = (Vec::new(), Vec::new());
        for &r in regs {
            let (l, rt) = listed(self.exact_extent(r as usize, &row[..n]), row[n]);
            if l {
                left.push(r);
            }
            if rt {
                right.push(r);
            }
        }
        Some((row, left, right))
    }

    /// Per candidate row of `rows`, the regions of `regs` listed on each side, with the
    /// extent `(min, max)` of `h·v` given by `extent`.
    fn count_sides(
        &self,
        regs: &[u32],
        rows: &[f64],
        extent: impl Fn(&Self, usize, &[f64]) -> Option<(f64, f64)>,
    ) -> Vec<Sides> {
        let (n, w) = (self.x.n_theta, self.w);
        let mut counts = vec![Sides { left: 0, right: 0 }; rows.len() / w];
        for &r in regs {
            for (count, row) in counts.iter_mut().zip(rows.chunks_exact(w)) {
                let (l, rt) = listed(extent(self, r as usize, &row[..n]), row[n]);
                count.left += u32::from(l);
                count.right += u32::from(rt);
            }
        }
        counts
    }

    /// `(min, max)` of `h·v` over region r's scoring vertices; `None` without vertices.
    #[inline]
    fn score_extent(&self, r: usize, h: &[f64]) -> Option<(f64, f64)> {
        if self.x.vertex_offsets[r] == self.x.vertex_offsets[r + 1] {
            return None;
        }
        let n = self.x.n_theta;
        let v = &self.score_vertices[r * n * SCORE_VERTICES..(r + 1) * n * SCORE_VERTICES];
        let mut proj = [0.0; SCORE_VERTICES];
        for (i, &hi) in h.iter().enumerate() {
            let vi = &v[i * SCORE_VERTICES..(i + 1) * SCORE_VERTICES];
            for (p, &x) in proj.iter_mut().zip(vi) {
                *p += hi * x;
            }
        }
        let lo = proj.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = proj.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Some((lo, hi))
    }

    /// `(min, max)` of `h·v` over all of region r's vertices; `None` without vertices.
    fn exact_extent(&self, r: usize, h: &[f64]) -> Option<(f64, f64)> {
        let verts = vertex_rows(self.x, r);
        if verts.is_empty() {
            return None;
        }
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in verts.chunks_exact(self.x.n_theta) {
            let p = dot(h, v);
            lo = lo.min(p);
            hi = hi.max(p);
        }
        Some((lo, hi))
    }
}

/// (listed left, listed right) of a region with extent `(lo, hi)` along `h` (`None`: no
/// vertices, both sides), cut at `c`.
#[inline]
fn listed(extent: Option<(f64, f64)>, c: f64) -> (bool, bool) {
    let Some((lo, hi)) = extent else {
        return (true, true);
    };
    let left = lo < c - SIDE_TOL;
    let right = hi > c + SIDE_TOL;
    let thin = !(left || right); // within SIDE_TOL of the hyperplane: on both sides
    (left || thin, right || thin)
}

fn vertex_rows<'a>(x: &TreeInput<'a>, r: usize) -> &'a [f64] {
    let n = x.n_theta;
    &x.vertices[x.vertex_offsets[r] as usize * n..x.vertex_offsets[r + 1] as usize * n]
}

/// `a·b` summed left to right.
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |s, (x, y)| s + x * y)
}

fn to_u32(k: usize) -> Result<u32, CoreError> {
    u32::try_from(k).map_err(|_| too_big())
}

fn too_big() -> CoreError {
    CoreError::TreeBuild("the tree outgrew 32-bit indices".into())
}

#[cfg(test)]
mod tests;
