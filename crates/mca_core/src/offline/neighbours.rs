//! The regions across every facet of every region (the adjacency the walk of `walk.rs`
//! steps along), from the regions' facet rows and vertices.
//!
//! Region `r'` is listed across facet row `k = [a, c]` of region `r` (`a·θ ≤ c`, `|a| = 1`)
//! when one of its own rows is that hyperplane reversed (`[a', c'] ≈ −[a, c]` within
//! `tol`) and the two facets meet: the boxes of the regions' vertices on the hyperplane
//! (within `tol`) overlap by `tol`. A region sharing a piece of the facet has its own
//! boundary there, a facet in the same hyperplane, so the list is complete (up to the
//! rounding of the two rows, which come from different active sets); a region whose facet
//! touches the facet only at a lower-dimensional face may be listed too (the walk picks
//! among the listed ones the region it enters). A region without vertices (vertex
//! enumeration failed) meets every facet it matches. Matching rows are found by sorting
//! all rows by a fixed projection (a row and its reverse project to opposite values);
//! the work is split over threads, the result does not depend on their number.

use super::splitmix::uniform_at;
use crate::CoreError;

/// The regions of a table as the builder has them (stacked rows, `offsets` per region).
pub struct NeighbourInput<'a> {
    /// Dimension n of θ.
    pub n_theta: usize,
    /// Facet rows `[a, c]`, `n + 1` each, `|a| = 1`.
    pub facets: &'a [f64],
    /// Per region, where its facet rows start (`n_regions + 1` entries).
    pub facet_offsets: &'a [u32],
    /// Vertex rows, `n` each.
    pub vertices: &'a [f64],
    /// Per region, where its vertices start (`n_regions + 1`; none: unknown).
    pub vertex_offsets: &'a [u32],
}

/// Per facet row (of the stacked `facets`), the regions across it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Neighbours {
    /// `n_facet_rows + 1` offsets into `regions`.
    pub offsets: Vec<u32>,
    /// The listed regions, facet row after facet row, each list in increasing index.
    pub regions: Vec<u32>,
}

/// A box, or everything (`lo = −∞`, `hi = +∞`) where vertices are unknown.
#[derive(Clone, Debug)]
struct Bounds {
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl Bounds {
    fn everything(n: usize) -> Bounds {
        Bounds {
            lo: vec![f64::NEG_INFINITY; n],
            hi: vec![f64::INFINITY; n],
        }
    }

    fn overlaps(&self, other: &Bounds, tol: f64) -> bool {
        (0..self.lo.len())
            .all(|i| self.lo[i] <= other.hi[i] + tol && other.lo[i] <= self.hi[i] + tol)
    }
}

/// The regions across every facet row (the module's rule), with `threads` workers.
pub fn region_neighbours(
    x: &NeighbourInput<'_>,
    tol: f64,
    threads: usize,
) -> Result<Neighbours, CoreError> {
    check(x)?;
    let n = x.n_theta;
    let w = n + 1;
    let n_rows = x.facets.len() / w;
    let n_regions = x.facet_offsets.len() - 1;
    let mut region_of = vec![0u32; n_rows];
    for r in 0..n_regions {
        region_of[x.facet_offsets[r] as usize..x.facet_offsets[r + 1] as usize].fill(r as u32);
    }
    let weights: Vec<f64> = (0..w as u64)
        .map(|i| 0.5 + uniform_at(0x6e65_6967, i))
        .collect();
    let project = |k: usize| dot(&weights, &x.facets[k * w..(k + 1) * w]);
    let keys: Vec<f64> = (0..n_rows).map(project).collect();
    let mut order: Vec<u32> = (0..n_rows as u32).collect();
    order.sort_by(|&i, &j| keys[i as usize].total_cmp(&keys[j as usize]));
    let sorted: Vec<f64> = order.iter().map(|&k| keys[k as usize]).collect();
    let window = tol * weights.iter().sum::<f64>();
    let facet_boxes: Vec<Bounds> = (0..n_rows)
        .map(|k| facet_bounds(x, region_of[k] as usize, &x.facets[k * w..(k + 1) * w], tol))
        .collect();
    let threads = threads.clamp(1, n_rows.max(1));
    let chunk = n_rows.div_ceil(threads);
    let lists: Vec<Vec<Vec<u32>>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let (keys, order, sorted, region_of, facet_boxes) =
                    (&keys, &order, &sorted, &region_of, &facet_boxes);
                s.spawn(move || {
                    let (lo, hi) = ((t * chunk).min(n_rows), ((t + 1) * chunk).min(n_rows));
                    (lo..hi)
                        .map(|k| {
                            let from = sorted.partition_point(|&v| v < -keys[k] - window);
                            let to = sorted.partition_point(|&v| v <= -keys[k] + window);
                            let row = &x.facets[k * w..(k + 1) * w];
                            let mut list: Vec<u32> = order[from..to]
                                .iter()
                                .map(|&k2| k2 as usize)
                                .filter(|&k2| {
                                    let other = &x.facets[k2 * w..(k2 + 1) * w];
                                    region_of[k2] != region_of[k]
                                        && row.iter().zip(other).all(|(p, q)| (p + q).abs() <= tol)
                                        && facet_boxes[k].overlaps(&facet_boxes[k2], tol)
                                })
                                .map(|k2| region_of[k2])
                                .collect();
                            list.sort_unstable();
                            list.dedup();
                            list
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("neighbour worker panicked"))
            .collect()
    });
    let mut offsets = Vec::with_capacity(n_rows + 1);
    offsets.push(0u32);
    let mut regions = Vec::new();
    for list in lists.into_iter().flatten() {
        regions.extend_from_slice(&list);
        let end = u32::try_from(regions.len())
            .map_err(|_| CoreError::BadArgument("more than 2^32 neighbour entries".into()))?;
        offsets.push(end);
    }
    Ok(Neighbours { offsets, regions })
}

fn check(x: &NeighbourInput<'_>) -> Result<(), CoreError> {
    let n = x.n_theta;
    let bad = |why: String| Err(CoreError::BadArgument(format!("region_neighbours: {why}")));
    if n == 0 || x.facets.len() % (n + 1) != 0 || x.vertices.len() % n != 0 {
        return bad(format!(
            "facets / vertices do not have rows of {} / {n}",
            n + 1
        ));
    }
    for (name, offs, rows) in [
        ("facet", x.facet_offsets, x.facets.len() / (n + 1)),
        ("vertex", x.vertex_offsets, x.vertices.len() / n),
    ] {
        let monotone = offs.windows(2).all(|w| w[0] <= w[1]);
        if offs.first() != Some(&0) || !monotone || offs.last().map(|&o| o as usize) != Some(rows) {
            return bad(format!("{name} offsets must rise from 0 to {rows}"));
        }
    }
    if x.facet_offsets.len() != x.vertex_offsets.len() {
        return bad("facet and vertex offsets count different regions".into());
    }
    Ok(())
}

fn dot(a: &[f64], v: &[f64]) -> f64 {
    a.iter().zip(v).map(|(x, y)| x * y).sum()
}

/// The box of region `r`'s vertices within `tol` of the hyperplane `row` (everything for a
/// region without vertices; an empty box, which meets nothing, if none is on it).
fn facet_bounds(x: &NeighbourInput<'_>, r: usize, row: &[f64], tol: f64) -> Bounds {
    let n = x.n_theta;
    let (lo, hi) = (
        x.vertex_offsets[r] as usize,
        x.vertex_offsets[r + 1] as usize,
    );
    if lo == hi {
        return Bounds::everything(n);
    }
    let mut b = Bounds {
        lo: vec![f64::INFINITY; n],
        hi: vec![f64::NEG_INFINITY; n],
    };
    for v in x.vertices[lo * n..hi * n].chunks_exact(n) {
        if (dot(&row[..n], v) - row[n]).abs() <= tol {
            for (i, &vi) in v.iter().enumerate() {
                b.lo[i] = b.lo[i].min(vi);
                b.hi[i] = b.hi[i].max(vi);
            }
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The unit square cut into a 2×2 grid of regions (0: lower left, 1: lower right,
    /// 2: upper left, 3: upper right).
    fn grid() -> (Vec<f64>, Vec<u32>, Vec<f64>, Vec<u32>) {
        let mut facets = Vec::new();
        let mut verts = Vec::new();
        for (x0, y0) in [(0.0, 0.0), (0.5, 0.0), (0.0, 0.5), (0.5, 0.5)] {
            let (x1, y1) = (x0 + 0.5, y0 + 0.5);
            facets.extend_from_slice(&[1.0, 0.0, x1, -1.0, 0.0, -x0, 0.0, 1.0, y1, 0.0, -1.0, -y0]);
            verts.extend_from_slice(&[x0, y0, x1, y0, x0, y1, x1, y1]);
        }
        (facets, vec![0, 4, 8, 12, 16], verts, vec![0, 4, 8, 12, 16])
    }

    fn input<'a>(f: &'a [f64], fo: &'a [u32], v: &'a [f64], vo: &'a [u32]) -> NeighbourInput<'a> {
        NeighbourInput {
            n_theta: 2,
            facets: f,
            facet_offsets: fo,
            vertices: v,
            vertex_offsets: vo,
        }
    }

    fn lists(nb: &Neighbours) -> Vec<Vec<u32>> {
        nb.offsets
            .windows(2)
            .map(|o| nb.regions[o[0] as usize..o[1] as usize].to_vec())
            .collect()
    }

    #[test]
    fn a_grid_lists_the_regions_across_each_facet_and_none_across_the_border() {
        let (facets, fo, verts, vo) = grid();
        let x = input(&facets, &fo, &verts, &vo);
        for threads in [1, 3] {
            let nb = region_neighbours(&x, 1e-9, threads).unwrap();
            let l = lists(&nb);
            // region 0: right x ≤ 0.5 → 1 (and 3, which touches the line x = 0.5 beyond it)
            assert_eq!(l[0], vec![1, 3]);
            assert_eq!(l[1], Vec::<u32>::new()); // x ≥ 0: the border
            assert_eq!(l[2], vec![2, 3]); // y ≤ 0.5 → the upper row
            assert_eq!(l[3], Vec::<u32>::new());
            // region 3: left x ≥ 0.5 → 0 and 2; bottom y ≥ 0.5 → 0 and 1
            assert_eq!(l[13], vec![0, 2]);
            assert_eq!(l[15], vec![0, 1]);
        }
    }

    #[test]
    fn a_region_without_vertices_is_found_by_its_reversed_row() {
        let (facets, fo, mut verts, _) = grid();
        verts.drain(8..16); // region 1 has no vertices
        let vo = vec![0, 4, 4, 8, 12];
        let x = input(&facets, &fo, &verts, &vo);
        let l = lists(&region_neighbours(&x, 1e-9, 2).unwrap());
        assert_eq!(l[0], vec![1, 3]); // 1 by its row x ≥ 0.5
        assert_eq!(l[15], vec![0, 1]); // region 3's bottom: 1 by its row y ≤ 0.5
        assert_eq!(l[5], vec![0, 2]); // region 1's left facet, from the others' vertices
    }

    #[test]
    fn malformed_input_is_refused() {
        let (facets, fo, verts, _) = grid();
        let vo = vec![0, 4, 8, 12, 15];
        let x = input(&facets, &fo, &verts, &vo);
        let e = region_neighbours(&x, 1e-9, 1).unwrap_err().to_string();
        assert!(e.contains("vertex offsets"), "{e}");
    }
}
