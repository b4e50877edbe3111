//! Synthetic partitions of a box with a hand-built tree (seeded, reproducible).

use super::{AxisArrays, AxisMpc, Rng};

/// Options of the synthetic partition.
#[derive(Clone, Copy, Debug)]
pub struct Synth {
    pub n_theta: usize,
    pub n_u: usize,
    /// Depth of the k-d grid of cells (2^depth cells, each split in two regions).
    pub depth: u32,
    /// Probability of stopping the tree early at a coarser cell (more candidates per leaf).
    pub p_coarse: f64,
    /// Shrink every region's random facet by this much, leaving infeasible gaps (fallback).
    pub gap: f64,
    pub seed: u64,
}

/// A box `[-2, 3]^n` cut into a k-d grid of `2^depth` cells (axis `level % n` at the middle),
/// each cell cut into two regions by a random hyperplane through an interior point. The tree
/// is hand-built: the k-d splits, sometimes stopped early (a leaf then lists every region of
/// its sub-box in a shuffled order), sometimes continued one level by the cell's own random
/// hyperplane (each side's leaf lists its region first, sometimes the other one after it).
pub fn synthetic(o: Synth) -> AxisArrays {
    let n = o.n_theta;
    let mut rng = Rng(o.seed);
    let (lo, hi) = (vec![-2.0; n], vec![3.0; n]);
    let mut b = Builder {
        n,
        n_u: o.n_u,
        rng: &mut rng,
        facets: Vec::new(),
        region_facet_offsets: vec![0],
        laws: Vec::new(),
        hyper: Vec::new(),
        children: Vec::new(),
        leaf_offsets: vec![0],
        leaf_regions: Vec::new(),
        gap: o.gap,
    };
    // Regions first: cell c (in k-d order) holds regions 2c (below) and 2c+1 (above).
    let mut cells = Vec::new();
    kd_cells(&lo, &hi, 0, o.depth, &mut cells);
    let splits: Vec<Vec<f64>> = cells.iter().map(|(l, h)| b.split_cell(l, h)).collect();
    // Then the tree over the same k-d structure.
    let mut next_cell = 0usize;
    let root = b.tree(&lo, &hi, 0, o.depth, o.p_coarse, &splits, &mut next_cell);
    assert!(
        root == 0 || root == -1,
        "root is node 0, or leaf 0 without nodes"
    );
    let q = 2 * n;
    let nz = o.n_u * 2;
    let mut h = vec![0.0; nz * nz];
    for i in 0..nz {
        h[i * nz + i] = 2.0;
    }
    let rand_vec =
        |rng: &mut Rng, k: usize| -> Vec<f64> { (0..k).map(|_| rng.uniform(-1.0, 1.0)).collect() };
    let f_theta = rand_vec(b.rng, nz * n);
    let f = rand_vec(b.rng, nz);
    let a = rand_vec(b.rng, q * nz);
    let bb: Vec<f64> = (0..q).map(|_| b.rng.uniform(5.0, 10.0)).collect();
    let s = rand_vec(b.rng, q * n);
    let n_regions = b.region_facet_offsets.len() - 1;
    let mut region_active_offsets = vec![0u32];
    let mut active = Vec::new();
    for r in 0..n_regions {
        for k in 0..(r % 3) {
            active.push(((r + k) % q) as u32);
        }
        region_active_offsets.push(active.len() as u32);
    }
    let two_dof = n == 5;
    AxisArrays {
        name: if two_dof { "surge" } else { "heave" }.into(),
        model: if two_dof { "2dof" } else { "1dof" }.into(),
        tracked: "specific_force".into(),
        tilt: two_dof.then(|| "pitch".to_string()),
        tilt_sign: -1.0,
        mpc: AxisMpc {
            sample_time_s: 0.1,
            horizon: 5,
            control_horizon: 2,
            parameter_names: (0..n).map(|i| format!("p{i}")).collect(),
            input_names: (0..o.n_u).map(|i| format!("u{i}")).collect(),
        },
        n_z: nz,
        n_constraints: q,
        h,
        f_theta,
        f,
        a,
        b: bb,
        s,
        theta_min: lo,
        theta_max: hi,
        region_facet_offsets: b.region_facet_offsets,
        facets: b.facets,
        laws: b.laws,
        region_active_offsets,
        active,
        tree_hyperplanes: b.hyper,
        tree_children: b.children,
        leaf_offsets: b.leaf_offsets,
        leaf_regions: b.leaf_regions,
        leaf_facet_skip: Vec::new(),
    }
}

fn kd_cells(lo: &[f64], hi: &[f64], level: u32, depth: u32, out: &mut Vec<(Vec<f64>, Vec<f64>)>) {
    if level == depth {
        out.push((lo.to_vec(), hi.to_vec()));
        return;
    }
    let i = level as usize % lo.len();
    let mid = 0.5 * (lo[i] + hi[i]);
    let (mut hi_l, mut lo_r) = (hi.to_vec(), lo.to_vec());
    hi_l[i] = mid;
    lo_r[i] = mid;
    kd_cells(lo, &hi_l, level + 1, depth, out);
    kd_cells(&lo_r, hi, level + 1, depth, out);
}

struct Builder<'r> {
    n: usize,
    n_u: usize,
    rng: &'r mut Rng,
    facets: Vec<f64>,
    region_facet_offsets: Vec<u32>,
    laws: Vec<f64>,
    hyper: Vec<f64>,
    children: Vec<i32>,
    leaf_offsets: Vec<u32>,
    leaf_regions: Vec<u32>,
    gap: f64,
}

impl Builder<'_> {
    /// Cut a cell by a random hyperplane `h·θ ≤ c` into two regions; returns `[h, c]`.
    fn split_cell(&mut self, lo: &[f64], hi: &[f64]) -> Vec<f64> {
        let n = self.n;
        let h: Vec<f64> = (0..n).map(|_| self.rng.uniform(-1.0, 1.0)).collect();
        let p: Vec<f64> = (0..n)
            .map(|i| {
                let q = 0.25 * (hi[i] - lo[i]);
                self.rng.uniform(lo[i] + q, hi[i] - q)
            })
            .collect();
        let c: f64 = h.iter().zip(&p).map(|(a, b)| a * b).sum();
        for side in [1.0, -1.0] {
            // Box facets θ_i ≤ hi_i and −θ_i ≤ −lo_i, then the split (shrunk by `gap`).
            for i in 0..n {
                let mut row = vec![0.0; n + 1];
                row[i] = 1.0;
                row[n] = hi[i];
                self.facets.extend_from_slice(&row);
                row[i] = -1.0;
                row[n] = -lo[i];
                self.facets.extend_from_slice(&row);
            }
            self.facets.extend(h.iter().map(|x| side * x));
            self.facets.push(side * c - self.gap);
            self.region_facet_offsets
                .push((self.facets.len() / (n + 1)) as u32);
            for _ in 0..self.n_u * (n + 1) {
                self.laws.push(self.rng.uniform(-3.0, 3.0));
            }
        }
        let mut row = h;
        row.push(c);
        row
    }

    fn leaf(&mut self, regions: &[u32]) -> i32 {
        self.leaf_regions.extend_from_slice(regions);
        self.leaf_offsets.push(self.leaf_regions.len() as u32);
        let j = self.leaf_offsets.len() - 2; // index of the leaf just added
        -(j as i32) - 1
    }

    fn node(&mut self, row: &[f64]) -> usize {
        self.hyper.extend_from_slice(row);
        self.children.extend_from_slice(&[0, 0]);
        self.children.len() / 2 - 1
    }

    /// Build the subtree of the sub-box `[lo, hi]` at `level`, whose cells start at
    /// `*next_cell`; returns the child code (node index or leaf code).
    #[allow(clippy::too_many_arguments, reason = "test helper recursion")]
    fn tree(
        &mut self,
        lo: &[f64],
        hi: &[f64],
        level: u32,
        depth: u32,
        p_coarse: f64,
        splits: &[Vec<f64>],
        next_cell: &mut usize,
    ) -> i32 {
        let n_cells = 1usize << (depth - level);
        if level == depth {
            let cell = *next_cell;
            *next_cell += 1;
            let (below, above) = ((2 * cell) as u32, (2 * cell + 1) as u32);
            if self.rng.unit() < 0.5 {
                let k = self.node(&splits[cell]);
                let extra = self.rng.unit() < 0.5;
                let (l_both, r_both) = ([below, above], [above, below]);
                let l = self.leaf(if extra { &l_both[..] } else { &l_both[..1] });
                let r = self.leaf(if extra { &r_both[..] } else { &r_both[..1] });
                self.children[2 * k] = l;
                self.children[2 * k + 1] = r;
                return k as i32;
            }
            let order = if self.rng.unit() < 0.5 {
                [below, above]
            } else {
                [above, below]
            };
            return self.leaf(&order);
        }
        if level > 0 && self.rng.unit() < p_coarse {
            let first = *next_cell;
            *next_cell += n_cells;
            let mut regions: Vec<u32> = (2 * first as u32..2 * (first + n_cells) as u32).collect();
            for i in (1..regions.len()).rev() {
                regions.swap(i, self.rng.below(i + 1));
            }
            return self.leaf(&regions);
        }
        // A k-d node θ_i ≤ mid with i = level % n, as `kd_cells` splits (lower half first).
        let n = self.n;
        let i = level as usize % n;
        let mid = 0.5 * (lo[i] + hi[i]);
        let mut row = vec![0.0; n + 1];
        row[i] = 1.0;
        row[n] = mid;
        let k = self.node(&row);
        let (mut hi_l, mut lo_r) = (hi.to_vec(), lo.to_vec());
        hi_l[i] = mid;
        lo_r[i] = mid;
        let l = self.tree(lo, &hi_l, level + 1, depth, p_coarse, splits, next_cell);
        let r = self.tree(&lo_r, hi, level + 1, depth, p_coarse, splits, next_cell);
        self.children[2 * k] = l;
        self.children[2 * k + 1] = r;
        k as i32
    }
}
