//! Point location in the stored binary search tree and evaluation of the affine law (allocation-free).
//!
//! The algorithm of docs/table-format.md, "Point location and the fallback", identical to the
//! Python reference `mca_server.table.axis.AxisTable.locate` / `law_at`:
//!
//! 1. the caller clamps θ into the box ([`AxisTable::clamp_to_box`]);
//! 2. descend from node 0: go left iff `h·θ ≤ c`, until a leaf;
//! 3. test the leaf's candidate regions in stored order; the first whose every facet has
//!    `a·θ − c ≤ 1e-9` is the answer (`inside = true`);
//! 4. otherwise the candidate with the smallest worst violation `max_j (a_j·θ − c_j)` (the
//!    first such in stored order) is used (`inside = false`).
//!
//! The answer is exactly that of steps 3–4 as written; the work is less (docs/table-format.md,
//! "Work saved"): two passes (containment with an early exit per candidate, then the
//! fallback resuming where pass 1 stopped), and for θ inside the box no test of the trailing
//! box facets nor of the facets the leaf's `leaf_facet_skip` mask says its cell implies.
//!
//! Every dot product is the plain left-to-right sum `((a0·θ0 + a1·θ1) + a2·θ2) + …` with one
//! rounding per operation (Rust never fuses into FMA unless asked), so results are
//! deterministic across machines. All functions here run on the hot path of the 1 kHz tick:
//! they allocate nothing and only index arrays whose ranges `table.rs` verified at load time.

use crate::index::Candidate;
pub use crate::index::INSIDE_TOL;
use crate::table::AxisTable;

/// Result of a point location.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Location {
    /// Region index (always valid: a fallback region when θ is outside every candidate).
    pub region: u32,
    /// `false` when θ lies in none of the candidates and the fallback region was used.
    pub inside: bool,
    /// Hyperplane tests done (tree nodes + facets evaluated): the exact, noise-free work.
    pub tests: u32,
}

/// A parameter vector with its dot product against a stored row `[a_0 … a_{n-1}, c]`.
/// Implemented for fixed sizes (fully unrolled, one bounds check) and for any size; both
/// sum in the same order, so they give bit-identical results.
pub(crate) trait Theta {
    /// `a·θ` for a row whose first `n_theta` entries are `a`, summed left to right.
    fn dot(&self, row: &[f64]) -> f64;
}

impl<const N: usize> Theta for [f64; N] {
    #[inline(always)]
    fn dot(&self, row: &[f64]) -> f64 {
        let a = &row[..N];
        let mut s = a[0] * self[0];
        for i in 1..N {
            s += a[i] * self[i];
        }
        s
    }
}

/// Any-size θ (the dimensions without a specialised path).
pub(crate) struct AnyTheta<'a>(pub(crate) &'a [f64]);

impl Theta for AnyTheta<'_> {
    #[inline(always)]
    fn dot(&self, row: &[f64]) -> f64 {
        let t = self.0;
        let a = &row[..t.len()];
        let mut s = a[0] * t[0];
        for i in 1..t.len() {
            s += a[i] * t[i];
        }
        s
    }
}

/// Calls `$body` with `$t` bound to a `Theta` for `$theta`: the fixed-size fast paths for
/// the model dimensions of the project (3 for 1-DOF, 5 for 2-DOF), any size otherwise.
macro_rules! with_theta {
    ($theta:expr, |$t:ident| $body:expr) => {{
        let theta: &[f64] = $theta;
        if let Ok($t) = <&[f64; 5]>::try_from(theta) {
            $body
        } else if let Ok($t) = <&[f64; 3]>::try_from(theta) {
            $body
        } else {
            let $t = &AnyTheta(theta);
            $body
        }
    }};
}

impl AxisTable {
    /// Clamp θ into `[theta_min, theta_max]` in place (step 1). A NaN stays NaN (it is not
    /// silently turned into a number). Allocation-free.
    ///
    /// # Panics
    /// If `theta.len() != n_theta`.
    pub fn clamp_to_box(&self, theta: &mut [f64]) {
        assert_eq!(theta.len(), self.n_theta, "theta must have n_theta entries");
        for ((t, &lo), &hi) in theta.iter_mut().zip(&self.theta_min).zip(&self.theta_max) {
            // lo <= hi and both finite: checked at load, so `clamp` cannot panic.
            *t = t.clamp(lo, hi);
        }
    }

    /// Locate the region of θ with the tree (steps 2–4). Allocation-free.
    ///
    /// θ should be clamped into the box first. A non-finite θ gives region 0 with
    /// `inside = false` and `tests = 0` (the caller rejects such inputs before they get here).
    ///
    /// # Panics
    /// If `theta.len() != n_theta`.
    pub fn locate(&self, theta: &[f64]) -> Location {
        assert_eq!(theta.len(), self.n_theta, "theta must have n_theta entries");
        if !theta.iter().all(|x| x.is_finite()) {
            return NON_FINITE;
        }
        with_theta!(theta, |t| self.locate_with(t, self.in_box(theta)))
    }

    /// Locate θ and write the first move `u = F_i θ + g_i` of its region into `u_out`
    /// (`n_u` entries). Allocation-free: the output buffer is the caller's.
    ///
    /// # Panics
    /// If `theta.len() != n_theta` or `u_out.len() != n_u`.
    pub fn evaluate_into(&self, theta: &[f64], u_out: &mut [f64]) -> Location {
        assert_eq!(theta.len(), self.n_theta, "theta must have n_theta entries");
        assert_eq!(u_out.len(), self.n_u, "u_out must have n_u entries");
        if !theta.iter().all(|x| x.is_finite()) {
            u_out.fill(f64::NAN);
            return NON_FINITE;
        }
        with_theta!(theta, |t| {
            let (leaf, mut tests) = self.descend(t);
            let candidates = self.leaf_entries(leaf);
            // The first candidate is usually the answer: evaluate its law before testing
            // its facets, so that the law's memory loads overlap the tests (the result is
            // the same; it is recomputed when another region is found). Leaves are never
            // empty (checked at load).
            let first = candidates.clone().next().map_or(0, |c| c.region as usize);
            self.law_with(t, first, u_out);
            let (region, inside) = self.scan(t, self.in_box(theta), candidates, &mut tests);
            if region as usize != first {
                self.law_with(t, region as usize, u_out);
            }
            Location {
                region,
                inside,
                tests,
            }
        })
    }

    /// Reference point location: a linear scan over all regions in index order (first region
    /// containing θ; else the least worst violation over all regions). For tests and
    /// benchmarks; allocation-free, `tests` counts facets evaluated.
    ///
    /// # Panics
    /// If `theta.len() != n_theta`.
    pub fn locate_sequential(&self, theta: &[f64]) -> Location {
        assert_eq!(theta.len(), self.n_theta, "theta must have n_theta entries");
        if !theta.iter().all(|x| x.is_finite()) {
            return NON_FINITE;
        }
        with_theta!(theta, |t| {
            let mut tests = 0;
            let (region, inside) = self.scan(t, self.in_box(theta), self.all_regions(), &mut tests);
            Location {
                region,
                inside,
                tests,
            }
        })
    }

    /// The law of `region` at θ into `u_out`, with the same summation as `evaluate_into`
    /// (`(F_i θ) + g_i`, the product summed left to right). Allocation-free.
    ///
    /// # Panics
    /// If `region >= n_regions()`, `theta.len() != n_theta` or `u_out.len() != n_u`.
    pub fn law_into(&self, region: usize, theta: &[f64], u_out: &mut [f64]) {
        assert_eq!(theta.len(), self.n_theta, "theta must have n_theta entries");
        assert_eq!(u_out.len(), self.n_u, "u_out must have n_u entries");
        assert!(region < self.n_regions(), "region out of range");
        with_theta!(theta, |t| self.law_with(t, region, u_out))
    }

    #[inline(always)]
    fn locate_with<T: Theta>(&self, t: &T, in_box: bool) -> Location {
        let (leaf, mut tests) = self.descend(t);
        let (region, inside) = self.scan(t, in_box, self.leaf_entries(leaf), &mut tests);
        Location {
            region,
            inside,
            tests,
        }
    }

    /// Whether θ lies inside the parameter box (then the trailing box facets of every
    /// region hold and are not tested).
    #[inline(always)]
    pub(crate) fn in_box(&self, theta: &[f64]) -> bool {
        theta
            .iter()
            .zip(self.theta_min.iter().zip(&self.theta_max))
            .all(|(t, (lo, hi))| lo <= t && t <= hi)
    }

    /// Step 2: descend the tree from node 0 to a leaf; (leaf, hyperplane tests done).
    #[inline(always)]
    fn descend<T: Theta>(&self, t: &T) -> (usize, u32) {
        let n = self.n_theta;
        let w = n + 1;
        if self.tree_children.is_empty() {
            return (0, 0);
        }
        // Children were checked to be in range and acyclic at load, so the loop ends at a
        // leaf after at most `tree_depth` tests. A branch (not a select) on the test lets
        // the CPU run ahead on the predicted side: for slowly moving θ, as in a drive, the
        // path repeats and the descent costs little more than its loads.
        let mut tests = 0u32;
        let mut k = 0usize;
        loop {
            let row = &self.tree_hyperplanes[k * w..k * w + w];
            tests += 1;
            let child = if t.dot(row) <= row[n] {
                self.tree_children[2 * k]
            } else {
                self.tree_children[2 * k + 1]
            };
            if child < 0 {
                return ((!child) as usize, tests); // leaf code −j−1 → j
            }
            k = child as usize;
        }
    }

    /// The candidates of `leaf` with their facet ranges and masks, in stored order.
    #[inline(always)]
    fn leaf_entries(&self, leaf: usize) -> impl Iterator<Item = Candidate> + Clone + '_ {
        let lo = self.leaf_offsets[leaf] as usize;
        let hi = self.leaf_offsets[leaf + 1] as usize;
        self.leaf_entries[lo..hi].iter().copied()
    }

    /// Every region as a candidate, in index order, without masks (the sequential scan).
    fn all_regions(&self) -> impl Iterator<Item = Candidate> + Clone + '_ {
        (0..self.n_regions() as u32)
            .map(|r| Candidate::new(r, &self.region_facet_offsets, &self.box_facets_from, 0))
    }

    /// The first region of `regions` containing θ, else the first with the least worst
    /// violation: the result of evaluating every facet of every candidate, found with each
    /// facet evaluated at most once, in two passes.
    ///
    /// 1. Containment: each candidate is tested until its first facet with `a·θ − c >
    ///    INSIDE_TOL`; the first candidate with none contains θ. Its position (facet index
    ///    and running worst violation) is kept for the first [`RESUME_SLOTS`] candidates.
    ///    For θ in the box a candidate's row 0 is read from `region_first_rows` (the same
    ///    numbers, a compact per-region copy that stays in cache).
    /// 2. Only if no candidate contains θ (θ outside the feasible set): the fallback. Each
    ///    kept candidate resumes where pass 1 stopped; a candidate is abandoned as soon as
    ///    its running worst violation reaches the best fallback found so far (it can then
    ///    not become the fallback, which needs a strictly smaller value).
    ///
    /// Candidates past the first `RESUME_SLOTS` (leaves that large are rare) are evaluated
    /// in full during pass 1 instead, with the same abandonment among themselves. `regions`
    /// is never empty (checked at load). Allocation-free: the kept positions live on the
    /// stack.
    #[inline(always)]
    fn scan<T: Theta, I>(&self, t: &T, in_box: bool, regions: I, tests: &mut u32) -> (u32, bool)
    where
        I: Iterator<Item = Candidate> + Clone,
    {
        let mut resume = [(0u32, f64::NEG_INFINITY); RESUME_SLOTS];
        // best fallback among the candidates evaluated in full in pass 1 (index ≥ slots)
        let mut late_best = (u32::MAX, f64::INFINITY);
        let mut first = u32::MAX;
        for (i, c) in regions.clone().enumerate() {
            let r = c.region;
            if i == 0 {
                first = r;
            }
            let facets = self.facet_rows(&c, in_box);
            if i < RESUME_SLOTS {
                let mut worst = f64::NEG_INFINITY; // a region without facets contains everything
                let mut next = facets.len();
                let mut from = 0;
                // Row 0 (the one that most often rejects a query) from the regions' compact
                // copy when it is tested: 48 B per region, it stays cached.
                if in_box && c.skip & 1 == 0 && facets.len() > 0 {
                    let w = self.n_theta + 1;
                    let row = &self.region_first_rows[r as usize * w..(r as usize + 1) * w];
                    *tests += 1;
                    let violation = t.dot(row) - row[self.n_theta];
                    worst = violation;
                    from = 1;
                    if violation > INSIDE_TOL {
                        resume[i] = (1, worst);
                        continue;
                    }
                }
                for (j, row) in facets.starting_at(from).tested() {
                    *tests += 1;
                    let violation = t.dot(row) - row[self.n_theta];
                    worst = worst.max(violation);
                    if violation > INSIDE_TOL {
                        next = from + j + 1;
                        break;
                    }
                }
                if worst <= INSIDE_TOL {
                    return (r, true);
                }
                resume[i] = (next as u32, worst);
            } else if let Some(worst) =
                self.worst_violation(t, facets, 0, f64::NEG_INFINITY, late_best.1, tests)
            {
                if worst <= INSIDE_TOL {
                    return (r, true);
                }
                if worst < late_best.1 {
                    late_best = (r, worst);
                }
            }
        }
        let mut best = (u32::MAX, f64::INFINITY);
        for (c, &(next, worst)) in regions.zip(&resume) {
            if worst >= best.1 {
                continue;
            }
            let r = c.region;
            let facets = self.facet_rows(&c, in_box);
            if let Some(worst) =
                self.worst_violation(t, facets, next as usize, worst, best.1, tests)
            {
                if worst < best.1 {
                    best = (r, worst);
                }
            }
        }
        if late_best.1 < best.1 {
            best = late_best;
        }
        // Only when every violation overflowed to +inf: keep the answer a valid region.
        (if best.0 == u32::MAX { first } else { best.0 }, false)
    }

    /// The worst violation over `facets[from..]`, starting from `worst`; `None` as soon as
    /// it reaches `abandon_at` (the candidate cannot beat the best fallback so far).
    #[inline(always)]
    fn worst_violation<T: Theta>(
        &self,
        t: &T,
        facets: Facets<'_>,
        from: usize,
        mut worst: f64,
        abandon_at: f64,
        tests: &mut u32,
    ) -> Option<f64> {
        for (_, row) in facets.starting_at(from).tested() {
            *tests += 1;
            let violation = t.dot(row) - row[self.n_theta];
            if violation > worst {
                worst = violation;
                if worst >= abandon_at {
                    return None;
                }
            }
        }
        Some(worst)
    }

    /// The facets of a candidate to test: for θ in the box, without its trailing box facets
    /// and without those its mask names (implied by the leaf's cell, docs/table-format.md).
    #[inline(always)]
    fn facet_rows(&self, c: &Candidate, in_box: bool) -> Facets<'_> {
        let w = self.n_theta + 1;
        let lo = c.facets_from as usize;
        let hi = if in_box {
            c.box_facets_from
        } else {
            c.facets_to
        } as usize;
        Facets {
            rows: &self.facets[lo * w..hi * w],
            width: w,
            skip: if in_box { c.skip } else { 0 },
        }
    }

    #[inline(always)]
    fn law_with<T: Theta>(&self, t: &T, region: usize, u_out: &mut [f64]) {
        let n = self.n_theta;
        let w = n + 1;
        let law = &self.laws[region * self.n_u * w..(region + 1) * self.n_u * w];
        for (u, row) in u_out.iter_mut().zip(law.chunks_exact(w)) {
            *u = t.dot(row) + row[n];
        }
    }
}

/// Candidates per leaf whose pass-1 position is kept for the fallback pass of `scan`
/// (16 bytes each on the stack).
const RESUME_SLOTS: usize = 64;

/// The facet rows of one region, `[a_0 … a_{n-1}, c]` each, with the mask of those not to
/// test (bit j: row j).
#[derive(Clone, Copy)]
struct Facets<'a> {
    rows: &'a [f64],
    width: usize,
    skip: u64,
}

impl<'a> Facets<'a> {
    #[inline(always)]
    fn len(&self) -> usize {
        self.rows.len() / self.width
    }

    /// The rows from `j` on (row `j` becomes row 0).
    #[inline(always)]
    fn starting_at(self, j: usize) -> Self {
        Facets {
            rows: &self.rows[j * self.width..],
            width: self.width,
            skip: self.skip.checked_shr(j as u32).unwrap_or(0),
        }
    }

    /// `(j, row j)` for every row to test.
    #[inline(always)]
    fn tested(self) -> impl Iterator<Item = (usize, &'a [f64])> {
        let skip = self.skip;
        self.rows
            .chunks_exact(self.width)
            .enumerate()
            .filter(move |&(j, _)| j >= 64 || (skip >> j) & 1 == 0)
    }
}

/// The answer for a non-finite θ.
const NON_FINITE: Location = Location {
    region: 0,
    inside: false,
    tests: 0,
};
