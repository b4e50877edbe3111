//! The search index a table derives from its arrays at load, for the point location: per
//! region where its trailing box facets start, a compact copy of every region's facet row
//! 0, and each leaf's candidates in the form the scan reads them. Not stored in the file.
//!
//! Layering: this module reads plain arrays and knows neither the table nor the search;
//! `table.rs` builds the index with it, `locate.rs` reads it (table → index ← locate).

/// Tolerance of the region membership test `a·θ − c ≤ INSIDE_TOL` (same in Python).
pub const INSIDE_TOL: f64 = 1e-9;

/// A leaf candidate with what its scan needs in one place (derived at load from
/// `leaf_regions`, `region_facet_offsets`, the trailing box facets and `leaf_facet_skip`):
/// one load per candidate instead of four.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Candidate {
    pub(crate) region: u32,
    pub(crate) facets_from: u32,
    pub(crate) box_facets_from: u32,
    pub(crate) facets_to: u32,
    pub(crate) skip: u64,
}

impl Candidate {
    /// Region `r` as a candidate with mask `skip`.
    #[inline(always)]
    pub(crate) fn new(
        r: u32,
        region_facet_offsets: &[u32],
        box_facets_from: &[u32],
        skip: u64,
    ) -> Self {
        let i = r as usize;
        Candidate {
            region: r,
            facets_from: region_facet_offsets[i],
            box_facets_from: box_facets_from[i],
            facets_to: region_facet_offsets[i + 1],
            skip,
        }
    }
}

/// Per region, the start of its trailing run of facets that every θ inside the box
/// `[theta_min, theta_max]` satisfies *as computed*: rows with one nonzero coefficient `a_i`
/// (so the left-to-right dot product is exactly `a_i·θ_i`, monotone in θ_i) whose value at
/// the far end of the box, `a_i·θ_max,i − c` (or at θ_min,i for `a_i < 0`), is at most
/// `INSIDE_TOL`. The builder lists such facets last. Requires checked offsets.
pub(crate) fn trailing_box_facets(
    theta_min: &[f64],
    theta_max: &[f64],
    region_facet_offsets: &[u32],
    facets: &[f64],
) -> Vec<u32> {
    let n = theta_min.len();
    let w = n + 1;
    let implied = |row: &[f64]| -> bool {
        let mut nonzero = row[..n].iter().enumerate().filter(|(_, a)| **a != 0.0);
        match (nonzero.next(), nonzero.next()) {
            (Some((i, &a)), None) => {
                let far = if a > 0.0 { theta_max[i] } else { theta_min[i] };
                a * far - row[n] <= INSIDE_TOL
            }
            _ => false,
        }
    };
    region_facet_offsets
        .windows(2)
        .map(|o| {
            let lo = o[0] as usize;
            let mut from = o[1] as usize;
            while from > lo && implied(&facets[(from - 1) * w..from * w]) {
                from -= 1;
            }
            from as u32
        })
        .collect()
}

/// Facet row 0 of every region (zeros for a region without facets), rows of `n_theta + 1`.
pub(crate) fn first_rows(n_theta: usize, region_facet_offsets: &[u32], facets: &[f64]) -> Vec<f64> {
    let w = n_theta + 1;
    let n_regions = region_facet_offsets.len() - 1;
    let mut out = vec![0.0; n_regions * w];
    for (r, row) in out.chunks_exact_mut(w).enumerate() {
        let k = region_facet_offsets[r] as usize;
        if region_facet_offsets[r + 1] as usize > k {
            row.copy_from_slice(&facets[k * w..(k + 1) * w]);
        }
    }
    out
}

/// The scan's view of every `leaf_regions` entry (mask 0 where `leaf_facet_skip` is empty).
/// Requires checked arrays and `box_facets_from`.
pub(crate) fn candidates(
    leaf_regions: &[u32],
    leaf_facet_skip: &[u64],
    region_facet_offsets: &[u32],
    box_facets_from: &[u32],
) -> Vec<Candidate> {
    leaf_regions
        .iter()
        .enumerate()
        .map(|(k, &r)| {
            let skip = leaf_facet_skip.get(k).copied().unwrap_or(0);
            Candidate::new(r, region_facet_offsets, box_facets_from, skip)
        })
        .collect()
}
