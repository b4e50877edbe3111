//! Point location by walking from the previous tick's region, for tables that store the
//! regions across each facet (`neighbour_offsets`, `neighbours`: docs/table-format.md).
//!
//! At 1 kHz θ moves little from one tick to the next, so the region of the last tick
//! usually still holds it; when it does not, the segment from the last point to θ crosses
//! a few facets. The walk (after the straight-line walk of triangulations):
//!
//! 1. test θ against the current region's facets; inside: done (`inside = true`);
//! 2. otherwise the segment `p0 → θ` leaves the region through the violated facet it meets
//!    first, at `x`; of the regions listed across that facet, step into the one that holds
//!    `x` (within `ENTER_TOL`) and reaches farthest along the segment (else the first
//!    listed), and repeat;
//! 3. a facet with nobody across is (nearly always) the feasible set's boundary, and θ lies
//!    outside the feasible set; the tree answers then (its fallback region, `inside =
//!    false`), so that a list that misses a neighbour (two rows of one hyperplane rounded
//!    apart) costs a tree search, never a wrong answer.
//!
//! Without a valid start (the first tick of a cue, after a non-finite θ, after a θ outside
//! the box or the feasible set) or after `MAX_WALK_STEPS` steps, the tree answers
//! (`AxisTable::evaluate_into`) and the walk starts from its region next time. The walk
//! answers only with a region that holds θ, so it finds θ inside exactly where the tree
//! does; where θ lies on a boundary of several regions both are right (the law is
//! continuous there) but they may name different ones. Deterministic: the same θ sequence
//! gives the same regions. Allocation-free.

use crate::locate::{AnyTheta, Location, Theta, INSIDE_TOL};
use crate::table::AxisTable;

/// Largest θ the walk keeps a point of (larger tables use the tree alone).
pub const MAX_WALK_THETA: usize = 8;
/// Steps after which the walk gives up and the tree answers.
pub const MAX_WALK_STEPS: u32 = 8;
/// How far outside a listed region the exit point may be for the walk to enter it.
const ENTER_TOL: f64 = 1e-7;

/// Where the last walk of one axis ended: a region and a point of it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WalkState {
    region: u32,
    point: [f64; MAX_WALK_THETA],
    valid: bool,
}

impl WalkState {
    /// Forget the start: the next location uses the tree.
    pub fn reset(&mut self) {
        self.valid = false;
    }

    fn set(&mut self, region: usize, point: &[f64]) {
        self.region = region as u32;
        self.point[..point.len()].copy_from_slice(point);
        self.valid = true;
    }
}

/// `a·x` for a stored row, as the tree's search sums it (left to right).
#[inline(always)]
fn dot(row: &[f64], x: &[f64]) -> f64 {
    AnyTheta(x).dot(row)
}

impl AxisTable {
    /// Whether the table stores the regions across each facet (then the core walks).
    pub fn has_neighbours(&self) -> bool {
        !self.neighbour_offsets.is_empty()
    }

    /// Locate θ (clamped into the box by the caller) by the walk from `state`, falling back
    /// to the tree, and write its region's first move into `u_out`; `state` is updated.
    /// Tables without neighbours locate with the tree alone (`evaluate_into`).
    ///
    /// # Panics
    /// If `theta.len() != n_theta` or `u_out.len() != n_u`.
    pub fn evaluate_walk(
        &self,
        theta: &[f64],
        state: &mut WalkState,
        u_out: &mut [f64],
    ) -> Location {
        let n = self.n_theta;
        assert_eq!(theta.len(), n, "theta must have n_theta entries");
        let usable = self.has_neighbours()
            && n <= MAX_WALK_THETA
            && theta.iter().all(|x| x.is_finite())
            && self.in_box(theta);
        if !usable {
            state.reset();
            return self.evaluate_into(theta, u_out);
        }
        let mut tests = 0;
        if state.valid {
            if let Some(loc) = self.walk(theta, state, &mut tests) {
                self.law_into(loc.region as usize, theta, u_out);
                return loc;
            }
        }
        let mut loc = self.evaluate_into(theta, u_out);
        loc.tests += tests;
        if loc.inside {
            state.set(loc.region as usize, theta);
        } else {
            state.reset();
        }
        loc
    }

    /// Steps 1–3 from `state` (valid, its point in its region): a region holding θ, or None
    /// (a facet with nobody across, or `MAX_WALK_STEPS` steps) for the tree to answer.
    fn walk(&self, theta: &[f64], state: &mut WalkState, tests: &mut u32) -> Option<Location> {
        let n = self.n_theta;
        let w = n + 1;
        let p0 = state.point;
        let p0 = &p0[..n];
        let mut d = [0.0; MAX_WALK_THETA];
        for i in 0..n {
            d[i] = theta[i] - p0[i];
        }
        let d = &d[..n];
        let mut x = [0.0; MAX_WALK_THETA];
        let mut r = state.region as usize;
        let mut t_done = 0.0f64;
        for _ in 0..MAX_WALK_STEPS {
            // θ and p0 are in the box, so is the segment: the box facets never cut it
            let (lo, hi) = (
                self.region_facet_offsets[r] as usize,
                self.box_facets_from[r] as usize,
            );
            let mut worst = f64::NEG_INFINITY;
            let mut exit = (usize::MAX, f64::INFINITY);
            for k in lo..hi {
                let row = &self.facets[k * w..(k + 1) * w];
                let v = dot(row, theta) - row[n];
                *tests += 1;
                worst = worst.max(v);
                if v > INSIDE_TOL {
                    let s = dot(row, d);
                    if s > 0.0 {
                        let t = (row[n] - dot(row, p0)) / s;
                        if t < exit.1 {
                            exit = (k, t);
                        }
                    }
                }
            }
            if worst <= INSIDE_TOL {
                state.set(r, theta);
                return Some(Location {
                    region: r as u32,
                    inside: true,
                    tests: *tests,
                });
            }
            let (k, t) = exit;
            if k == usize::MAX {
                return None; // violated only by facets the segment does not cross: bad start
            }
            let t_exit = t.clamp(t_done, 1.0);
            for i in 0..n {
                x[i] = p0[i] + t_exit * d[i];
            }
            let x = &x[..n];
            let across = self.neighbours_of(k);
            if across.is_empty() {
                return None; // the feasible set's boundary, or a missed neighbour: the tree
            }
            r = self.entered(across, x, d, t_exit, tests);
            t_done = t_exit;
        }
        None
    }

    /// Of the regions `across` a facet, the one the segment enters at `x` (parameter
    /// `t_exit`, direction `d`): among those that hold `x` within `ENTER_TOL` the one that
    /// reaches farthest along the segment, else the first listed. A region is tested facet
    /// by facet until one rejects `x` (most listed regions touch the facet elsewhere); only
    /// those that hold `x` are followed along the segment.
    fn entered(&self, across: &[u32], x: &[f64], d: &[f64], t_exit: f64, tests: &mut u32) -> usize {
        let n = self.n_theta;
        let w = n + 1;
        let mut best = (across[0] as usize, f64::NEG_INFINITY);
        for &c in across {
            let c = c as usize;
            let (lo, hi) = (
                self.region_facet_offsets[c] as usize,
                self.box_facets_from[c] as usize,
            );
            let rows = || (lo..hi).map(|k| &self.facets[k * w..(k + 1) * w]);
            let mut holds = true;
            for row in rows() {
                *tests += 1;
                if dot(row, x) - row[n] > ENTER_TOL {
                    holds = false;
                    break;
                }
            }
            if !holds {
                continue;
            }
            let mut reach = f64::INFINITY;
            for row in rows() {
                let s = dot(row, d);
                *tests += 1;
                if s > 0.0 {
                    reach = reach.min(t_exit + (row[n] - dot(row, x)) / s);
                }
            }
            if reach > best.1 {
                best = (c, reach);
            }
        }
        best.0
    }

    /// The regions listed across facet row `k`.
    #[inline(always)]
    fn neighbours_of(&self, k: usize) -> &[u32] {
        let lo = self.neighbour_offsets[k] as usize;
        let hi = self.neighbour_offsets[k + 1] as usize;
        &self.neighbours[lo..hi]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_tables::synth_table;

    /// The synthetic sway axis (region 0: ref ≤ 0, region 1: 0 ≤ ref ≤ ref_lim/2, beyond:
    /// outside the feasible set) with its neighbour lists: across region 0's `ref ≤ 0` is
    /// region 1 and back; nobody across `ref ≤ ref_lim/2` nor the box.
    fn walking_axis() -> AxisTable {
        let mut t = synth_table().axis("sway").expect("sway").clone();
        let n = t.n_theta;
        let rows = t.facets.len() / (n + 1);
        let region_of = |k: usize| (t.region_facet_offsets[1] as usize <= k) as u32;
        let lists: Vec<Vec<u32>> = (0..rows)
            .map(|k| {
                let row = &t.facets[k * (n + 1)..(k + 1) * (n + 1)];
                // the split ref = 0: the other region is across
                if row[n] == 0.0 && row[n - 1] != 0.0 {
                    vec![1 - region_of(k)]
                } else {
                    Vec::new()
                }
            })
            .collect();
        let mut offsets = vec![0u32];
        let mut flat = Vec::new();
        for l in &lists {
            flat.extend_from_slice(l);
            offsets.push(flat.len() as u32);
        }
        t.neighbour_offsets = offsets.into();
        t.neighbours = flat.into();
        t
    }

    fn theta(t: &AxisTable, reference: f64) -> Vec<f64> {
        let mut th = vec![0.0; t.n_theta];
        th[t.n_theta - 1] = reference * t.theta_max[t.n_theta - 1];
        th
    }

    #[test]
    fn the_walk_starts_by_the_tree_then_crosses_into_the_next_region() {
        let t = walking_axis();
        assert!(t.has_neighbours());
        let (mut state, mut u) = (WalkState::default(), vec![0.0; t.n_u]);
        let first = t.evaluate_walk(&theta(&t, -0.3), &mut state, &mut u);
        assert_eq!((first.region, first.inside), (0, true));
        let tree = t.locate(&theta(&t, -0.3));
        assert_eq!((first.region, first.inside), (tree.region, tree.inside));
        // still in region 0: the walk tests its facets only
        let stay = t.evaluate_walk(&theta(&t, -0.1), &mut state, &mut u);
        assert_eq!((stay.region, stay.inside), (0, true));
        let facets = t.box_facets_from[0] - t.region_facet_offsets[0];
        assert_eq!(stay.tests, facets);
        // across ref = 0 into region 1, whose law the output is
        let th = theta(&t, 0.2);
        let cross = t.evaluate_walk(&th, &mut state, &mut u);
        assert_eq!((cross.region, cross.inside), (1, true));
        let mut want = vec![0.0; t.n_u];
        t.law_into(1, &th, &mut want);
        assert_eq!(u, want);
    }

    #[test]
    fn beyond_the_feasible_set_the_tree_answers_and_the_next_walk_starts_from_it() {
        let t = walking_axis();
        let (mut state, mut u) = (WalkState::default(), vec![0.0; t.n_u]);
        t.evaluate_walk(&theta(&t, -0.5), &mut state, &mut u);
        // ref = 0.8 ref_lim lies beyond region 1's ref ≤ ref_lim/2, where nobody is across
        let beyond = theta(&t, 0.8);
        let out = t.evaluate_walk(&beyond, &mut state, &mut u);
        let tree = t.locate(&beyond);
        assert_eq!((out.region, out.inside), (tree.region, false));
        assert!(out.tests > tree.tests); // the walk's tests, then the tree's
        assert!(u.iter().all(|x| x.is_finite()) && !state.valid);
        // back inside: the tree again (no start), then the walk from its region
        let back = t.evaluate_walk(&theta(&t, 0.3), &mut state, &mut u);
        assert_eq!(
            (back.region, back.inside, back.tests),
            (1, true, t.locate(&theta(&t, 0.3)).tests)
        );
        assert!(state.valid);
    }

    #[test]
    fn a_non_finite_or_out_of_box_theta_resets_the_walk_to_the_tree() {
        let t = walking_axis();
        let (mut state, mut u) = (WalkState::default(), vec![0.0; t.n_u]);
        t.evaluate_walk(&theta(&t, -0.5), &mut state, &mut u);
        let mut bad = theta(&t, 0.2);
        bad[0] = f64::NAN;
        let loc = t.evaluate_walk(&bad, &mut state, &mut u);
        assert!(!loc.inside && u.iter().all(|x| x.is_nan()));
        assert!(!state.valid);
        let far = theta(&t, 2.0); // outside the box: the tree's fallback, walk forgotten
        let loc = t.evaluate_walk(&far, &mut state, &mut u);
        assert_eq!(loc, t.locate(&far));
        assert!(!state.valid);
    }
}
