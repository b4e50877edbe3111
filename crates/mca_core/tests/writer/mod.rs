//! Test-only `.mcat` writer (following docs/table-format.md, independent of `table.rs`) and a
//! generator of synthetic partitions with a hand-built tree, so the table and point-location
//! code is tested without Python. Not every test binary uses every helper.
#![allow(
    dead_code,
    reason = "shared by several test binaries, each using a subset"
)]

use serde_json::{json, Value};

pub const MAGIC: &[u8; 8] = b"\x89MCAT\r\n\x1a";
pub const PRODUCER: &str = "mca-test 0.0.1";
pub const CONFIG_HASH: [u8; 32] = [0xA5; 32];

/// SplitMix64: a tiny seeded generator (tests must be reproducible).
#[derive(Clone, Debug)]
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// Every field and array of one axis, exactly as the file stores them (flat, C order).
#[derive(Clone, Debug)]
pub struct AxisArrays {
    pub name: String,
    pub model: String,
    pub tracked: String,
    pub tilt: Option<String>,
    pub tilt_sign: f64,
    pub sample_time_s: f64,
    pub horizon: u32,
    pub control_horizon: u32,
    pub parameter_names: Vec<String>,
    pub input_names: Vec<String>,
    pub n_z: usize,
    pub n_constraints: usize,
    pub h: Vec<f64>,
    pub f_theta: Vec<f64>,
    pub f: Vec<f64>,
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    pub s: Vec<f64>,
    pub theta_min: Vec<f64>,
    pub theta_max: Vec<f64>,
    pub region_facet_offsets: Vec<u32>,
    pub facets: Vec<f64>,
    pub laws: Vec<f64>,
    pub region_active_offsets: Vec<u32>,
    pub active: Vec<u32>,
    pub tree_hyperplanes: Vec<f64>,
    pub tree_children: Vec<i32>,
    pub leaf_offsets: Vec<u32>,
    pub leaf_regions: Vec<u32>,
    /// Format 1.1's optional masks (written only when non-empty).
    pub leaf_facet_skip: Vec<u64>,
}

impl AxisArrays {
    pub fn n_theta(&self) -> usize {
        self.parameter_names.len()
    }
    pub fn n_u(&self) -> usize {
        self.input_names.len()
    }
    pub fn n_regions(&self) -> usize {
        self.region_facet_offsets.len() - 1
    }
    pub fn n_nodes(&self) -> usize {
        self.tree_children.len() / 2
    }
    pub fn n_leaves(&self) -> usize {
        self.leaf_offsets.len() - 1
    }

    /// Facet rows `[a, c]` of region `r`.
    pub fn facets_of(&self, r: usize) -> Vec<&[f64]> {
        let w = self.n_theta() + 1;
        let (lo, hi) = (
            self.region_facet_offsets[r] as usize,
            self.region_facet_offsets[r + 1] as usize,
        );
        self.facets[lo * w..hi * w].chunks_exact(w).collect()
    }

    /// (tree_depth, max_tests) as the format defines them; (0, 0) for a tree that is not
    /// proper (the loader must then reject the structure before looking at these numbers).
    pub fn tree_stats(&self) -> (u64, u64) {
        let leaf_cost = |j: usize| -> u64 {
            if j + 1 >= self.leaf_offsets.len() {
                return 0;
            }
            let (lo, hi) = (
                self.leaf_offsets[j] as usize,
                self.leaf_offsets[j + 1] as usize,
            );
            self.leaf_regions
                .get(lo..hi)
                .unwrap_or(&[])
                .iter()
                .map(|&r| {
                    let r = r as usize;
                    match (
                        self.region_facet_offsets.get(r),
                        self.region_facet_offsets.get(r + 1),
                    ) {
                        (Some(&a), Some(&b)) => u64::from(b.saturating_sub(a)),
                        _ => 0,
                    }
                })
                .sum()
        };
        if self.n_nodes() == 0 {
            return (0, leaf_cost(0));
        }
        let (mut depth, mut worst, mut visits) = (0u64, 0u64, 0usize);
        let mut stack = vec![(0usize, 1u64)];
        while let Some((k, d)) = stack.pop() {
            visits += 1;
            if visits > self.n_nodes() || k >= self.n_nodes() {
                return (0, 0);
            }
            for &c in &self.tree_children[2 * k..2 * k + 2] {
                if c >= 0 {
                    stack.push((c as usize, d + 1));
                } else {
                    depth = depth.max(d);
                    worst = worst.max(d + leaf_cost((-(c as i64) - 1) as usize));
                }
            }
        }
        (depth, worst)
    }

    /// Metadata of the axis, with its `arrays` entry.
    fn meta(&self, arrays: Value) -> Value {
        let (depth, max_tests) = self.tree_stats();
        json!({
            "name": self.name, "model": self.model, "tracked": self.tracked,
            "tilt": self.tilt, "tilt_sign": self.tilt_sign,
            "sample_time_s": self.sample_time_s,
            "horizon": self.horizon, "control_horizon": self.control_horizon,
            "parameter_names": self.parameter_names, "input_names": self.input_names,
            "n_theta": self.n_theta(), "n_u": self.n_u(), "n_z": self.n_z,
            "n_constraints": self.n_constraints, "n_regions": self.n_regions(),
            "n_facets": self.facets.len() / (self.n_theta() + 1),
            "n_nodes": self.n_nodes(), "n_leaves": self.n_leaves(),
            "tree_depth": depth, "max_tests": max_tests,
            "arrays": arrays,
        })
    }
}

/// The parts of a file before assembly, so tests can tamper with any of them.
#[derive(Clone, Debug)]
pub struct Parts {
    pub major: u16,
    pub minor: u16,
    pub config_hash: [u8; 32],
    pub producer: Vec<u8>,
    pub meta: Value,
    pub payload: Vec<u8>,
}

fn push_array(payload: &mut Vec<u8>, bytes: &[u8], dtype: &str, shape: &[usize]) -> Value {
    while payload.len() % 8 != 0 {
        payload.push(0);
    }
    let offset = payload.len();
    payload.extend_from_slice(bytes);
    json!({"offset": offset, "dtype": dtype, "shape": shape})
}

fn f64_bytes(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}
fn u32_bytes(v: &[u32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}
fn i32_bytes(v: &[i32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Lay out the arrays of every axis in the payload (each 8-aligned) and build the metadata.
pub fn parts(axes: &[AxisArrays], config: Value) -> Parts {
    let mut payload = Vec::new();
    let mut axes_meta = Vec::new();
    for ax in axes {
        let (n, m, nz, q) = (ax.n_theta(), ax.n_u(), ax.n_z, ax.n_constraints);
        let (r, nn, nl) = (ax.n_regions(), ax.n_nodes(), ax.n_leaves());
        let nf = ax.facets.len() / (n + 1);
        let (na, nlr) = (ax.active.len(), ax.leaf_regions.len());
        let f64s: [(&str, &[f64], Vec<usize>); 12] = [
            ("H", &ax.h, vec![nz, nz]),
            ("F", &ax.f_theta, vec![nz, n]),
            ("f", &ax.f, vec![nz]),
            ("A", &ax.a, vec![q, nz]),
            ("b", &ax.b, vec![q]),
            ("S", &ax.s, vec![q, n]),
            ("theta_min", &ax.theta_min, vec![n]),
            ("theta_max", &ax.theta_max, vec![n]),
            ("facets", &ax.facets, vec![nf, n + 1]),
            ("laws", &ax.laws, vec![r, m, n + 1]),
            ("tree_hyperplanes", &ax.tree_hyperplanes, vec![nn, n + 1]),
            ("", &[], vec![]),
        ];
        let u32s: [(&str, &[u32], Vec<usize>); 5] = [
            (
                "region_facet_offsets",
                &ax.region_facet_offsets,
                vec![r + 1],
            ),
            (
                "region_active_offsets",
                &ax.region_active_offsets,
                vec![r + 1],
            ),
            ("active", &ax.active, vec![na]),
            ("leaf_offsets", &ax.leaf_offsets, vec![nl + 1]),
            ("leaf_regions", &ax.leaf_regions, vec![nlr]),
        ];
        let mut arrays = serde_json::Map::new();
        for (name, v, shape) in &f64s {
            if !name.is_empty() {
                let spec = push_array(&mut payload, &f64_bytes(v), "f64", shape);
                arrays.insert(name.to_string(), spec);
            }
        }
        for (name, v, shape) in &u32s {
            let spec = push_array(&mut payload, &u32_bytes(v), "u32", shape);
            arrays.insert(name.to_string(), spec);
        }
        let spec = push_array(&mut payload, &i32_bytes(&ax.tree_children), "i32", &[nn, 2]);
        arrays.insert("tree_children".into(), spec);
        if !ax.leaf_facet_skip.is_empty() {
            let bytes: Vec<u8> = ax
                .leaf_facet_skip
                .iter()
                .flat_map(|x| x.to_le_bytes())
                .collect();
            let spec = push_array(&mut payload, &bytes, "u64", &[ax.leaf_facet_skip.len()]);
            arrays.insert("leaf_facet_skip".into(), spec);
        }
        axes_meta.push(ax.meta(Value::Object(arrays)));
    }
    while payload.len() % 8 != 0 {
        payload.push(0);
    }
    let hash_hex: String = CONFIG_HASH.iter().map(|b| format!("{b:02x}")).collect();
    Parts {
        major: 1,
        minor: 0,
        config_hash: CONFIG_HASH,
        producer: PRODUCER.as_bytes().to_vec(),
        meta: json!({
            "producer": PRODUCER,
            "config_hash": hash_hex,
            "config": config,
            "axes": axes_meta,
        }),
        payload,
    }
}

/// Assemble the file from its parts with a correct length and CRC.
pub fn assemble(p: &Parts) -> Vec<u8> {
    assemble_raw(
        p,
        &serde_json::to_vec(&p.meta).expect("metadata serialises"),
    )
}

/// Assemble with the metadata given as raw bytes (for invalid-JSON tests).
pub fn assemble_raw(p: &Parts, meta: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&p.major.to_le_bytes());
    out.extend_from_slice(&p.minor.to_le_bytes());
    out.extend_from_slice(&(meta.len() as u32).to_le_bytes());
    out.extend_from_slice(&(p.payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&p.config_hash);
    let mut producer = [0u8; 16];
    producer[..p.producer.len()].copy_from_slice(&p.producer);
    out.extend_from_slice(&producer);
    out.extend_from_slice(meta);
    while out.len() % 8 != 0 {
        out.push(0);
    }
    out.extend_from_slice(&p.payload);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// Recompute the trailing CRC after tampering with the bytes before it.
pub fn fix_crc(bytes: &mut [u8]) {
    let n = bytes.len() - 4;
    let crc = crc32fast::hash(&bytes[..n]);
    bytes[n..].copy_from_slice(&crc.to_le_bytes());
}

/// Encode axes with a small config into a valid file.
pub fn encode(axes: &[AxisArrays]) -> Vec<u8> {
    assemble(&parts(axes, json!({"engine": {"tick_rate_hz": 1000}})))
}

// ------------------------------------------------------------------ synthetic partitions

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
        sample_time_s: 0.1,
        horizon: 5,
        control_horizon: 2,
        parameter_names: (0..n).map(|i| format!("p{i}")).collect(),
        input_names: (0..o.n_u).map(|i| format!("u{i}")).collect(),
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
