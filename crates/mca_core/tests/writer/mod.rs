//! Test-only `.mcat` writer (following docs/table-format.md: its own keys, layout and CRC,
//! independent of the loader in `table/`, of which it borrows only the plain `AxisMpc` record)
//! and a generator of synthetic partitions with a hand-built tree, so the table and
//! point-location code is tested without Python. Not every test binary uses every helper.
#![allow(
    dead_code,
    unused_imports,
    reason = "shared by several test binaries, each using a subset"
)]

use mca_core::table::AxisMpc;
use serde_json::{json, Value};

mod fixtures;
mod synth;

pub use fixtures::{bad_array_msg, err, heave, surge, with_axis_meta};
pub use synth::{synthetic, Synth};

pub const MAGIC: &[u8; 8] = b"\x89MCAT\r\n\x1a";
pub const PRODUCER: &str = "mca-test 0.0.1";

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
    /// The MPC's step, horizons and names of θ and u (the core's plain description of them;
    /// this writer spells the keys itself).
    pub mpc: AxisMpc,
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
        self.mpc.parameter_names.len()
    }
    pub fn n_u(&self) -> usize {
        self.mpc.input_names.len()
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
            "sample_time_s": self.mpc.sample_time_s,
            "horizon": self.mpc.horizon, "control_horizon": self.mpc.control_horizon,
            "parameter_names": self.mpc.parameter_names, "input_names": self.mpc.input_names,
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
    let config_hash = mca_core::table::config_hash(&config);
    let hash_hex: String = config_hash.iter().map(|b| format!("{b:02x}")).collect();
    Parts {
        major: 1,
        minor: 0,
        config_hash,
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
