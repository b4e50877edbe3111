//! Loading and validation of `.mcat` region tables (see docs/table-format.md).
//!
//! [`Table::from_bytes`] performs every check of the format document (and the same structural
//! checks as the Python reader `mca_server.table_io`), so that the hot path in `locate.rs`
//! can index the flat arrays without further checks: every index it follows has been
//! verified to be in range and the tree is a proper binary tree rooted at node 0.
//! Loading allocates; nothing after it does.

use std::path::Path;
use std::sync::Arc;

use serde_json::Value;

use crate::index::{self, Candidate};
use crate::CoreError;

mod arrays;
mod meta;

use arrays::ArrayReader;
use meta::{parse_metadata, parse_producer, AxisMeta, Metadata};

/// The 8 magic bytes at offset 0.
pub const MAGIC: [u8; 8] = *b"\x89MCAT\r\n\x1a";
/// The format major version this reader reads.
pub const FORMAT_MAJOR: u16 = 1;
/// Bytes of the fixed header (magic … producer).
pub const HEADER_LEN: usize = 72;
/// Bytes of the trailing CRC-32.
pub const CRC_LEN: usize = 4;

/// A loaded, fully validated region table: one [`AxisTable`] per cueing axis.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    /// `format_minor` of the header (newer minors are accepted, additive only).
    pub format_minor: u16,
    /// Producer string of the header, e.g. `mca 0.1.0`.
    pub producer: String,
    /// SHA-256 of the resolved config (raw header bytes; compared by the caller).
    pub config_hash: [u8; 32],
    /// Metadata `config`: the Python `Config.to_dict()` (SI units, radians).
    pub config: Value,
    /// The axes, in file order.
    pub axes: Vec<AxisTable>,
}

/// One axis of a table: its mp-QP, regions, affine laws and point-location tree.
///
/// The arrays are kept flat and in C order exactly as in the file; they are private so that
/// the invariants checked at load time (which make the hot path panic-free) cannot be broken.
#[derive(Clone, Debug, PartialEq)]
pub struct AxisTable {
    /// `surge` | `sway` | `heave` | `yaw`.
    pub name: String,
    /// `2dof` | `1dof`.
    pub model: String,
    /// `specific_force` | `rate`.
    pub tracked: String,
    /// `pitch` | `roll` | `None` (1-DOF).
    pub tilt: Option<String>,
    /// Platform tilt angle = `tilt_sign` × model tilt.
    pub tilt_sign: f64,
    /// MPC sampling time T (s).
    pub sample_time_s: f64,
    /// Prediction horizon N.
    pub horizon: u32,
    /// Control horizon Nc (move blocking).
    pub control_horizon: u32,
    /// Names of θ, e.g. `pos_m, vel_m_s, tilt_rad, tilt_rate_rad_s, ref_m_s2`.
    pub parameter_names: Vec<String>,
    /// Names of u, e.g. `lin_acc_m_s2, tilt_acc_rad_s2`.
    pub input_names: Vec<String>,
    /// Dimension n of θ.
    pub n_theta: usize,
    /// Dimension m of the first move u.
    pub n_u: usize,
    /// Dimension of the QP variable z.
    pub n_z: usize,
    /// Lower corner of the parameter box.
    pub theta_min: Vec<f64>,
    /// Upper corner of the parameter box.
    pub theta_max: Vec<f64>,
    /// Deepest root-to-leaf path, in hyperplane tests (checked against the metadata).
    pub tree_depth: u32,
    /// Exact worst-case hyperplane tests of one query (checked against the metadata).
    pub max_tests: u32,
    pub(crate) n_constraints: usize,
    pub(crate) h: Vec<f64>,
    pub(crate) f_theta: Vec<f64>,
    pub(crate) f_lin: Vec<f64>,
    pub(crate) a: Vec<f64>,
    pub(crate) b: Vec<f64>,
    pub(crate) s: Vec<f64>,
    pub(crate) region_facet_offsets: Arc<[u32]>,
    pub(crate) facets: Arc<[f64]>,
    pub(crate) laws: Arc<[f64]>,
    pub(crate) region_active_offsets: Arc<[u32]>,
    pub(crate) active: Arc<[u32]>,
    pub(crate) tree_hyperplanes: Arc<[f64]>,
    pub(crate) tree_children: Arc<[i32]>,
    pub(crate) leaf_offsets: Arc<[u32]>,
    pub(crate) leaf_regions: Arc<[u32]>,
    /// Per region, where its trailing run of box facets starts (absolute facet index, between
    /// its two `region_facet_offsets`): facets a θ inside the box satisfies exactly, so
    /// `locate` need not test them for such θ. Derived at load, not stored in the file.
    pub(crate) box_facets_from: Arc<[u32]>,
    /// Per `leaf_regions` entry (or empty): bit j set = facet j of that candidate holds on
    /// the whole cell of the leaf, so it need not be tested for θ in the box (format 1.1).
    pub(crate) leaf_facet_skip: Arc<[u64]>,
    /// Per `leaf_regions` entry, the candidate as the scan reads it (derived at load).
    pub(crate) leaf_entries: Arc<[Candidate]>,
    /// Per region, its facet row 0 (zeros without facets): a compact copy (48 B per region
    /// for n = 5) that the scan reads first, so it stays cached (derived at load).
    pub(crate) region_first_rows: Arc<[f64]>,
}

/// The axis's parametric QP `min ½zᵀHz + (Fθ+f)ᵀz  s.t.  Az ≤ b + Sθ` (row-major slices).
#[derive(Clone, Copy, Debug)]
pub struct MpQp<'a> {
    /// H, `[n_z, n_z]`.
    pub h: &'a [f64],
    /// F, `[n_z, n_theta]`.
    pub f_theta: &'a [f64],
    /// f, `[n_z]`.
    pub f: &'a [f64],
    /// A, `[n_constraints, n_z]`.
    pub a: &'a [f64],
    /// b, `[n_constraints]`.
    pub b: &'a [f64],
    /// S, `[n_constraints, n_theta]`.
    pub s: &'a [f64],
    /// Number of constraints q.
    pub n_constraints: usize,
}

impl Table {
    /// Parse and validate a whole table file held in memory (every check of the format).
    /// Arrays equal bit for bit across axes (surge and sway of a symmetric platform) are
    /// kept once in memory ([`AxisTable::shares_arrays_with`]).
    pub fn from_bytes(bytes: &[u8]) -> Result<Table, CoreError> {
        let actual = bytes.len() as u64;
        if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC {
            let mut found = [0u8; 8];
            let n = bytes.len().min(8);
            found[..n].copy_from_slice(&bytes[..n]);
            if bytes.len() < MAGIC.len() && bytes == &MAGIC[..bytes.len()] {
                return Err(truncated("header", (HEADER_LEN + CRC_LEN) as u64, actual));
            }
            return Err(CoreError::BadMagic { found });
        }
        if bytes.len() < HEADER_LEN + CRC_LEN {
            return Err(truncated("header", (HEADER_LEN + CRC_LEN) as u64, actual));
        }
        let major = read_u16(bytes, 8);
        if major != FORMAT_MAJOR {
            return Err(CoreError::UnsupportedVersion { major });
        }
        let format_minor = read_u16(bytes, 10);
        let meta_len = u64::from(read_u32(bytes, 12));
        let payload_len = read_u64(bytes, 16);
        let payload_at = align8(HEADER_LEN as u64 + meta_len);
        let expected = payload_at
            .checked_add(payload_len)
            .and_then(|v| v.checked_add(CRC_LEN as u64))
            .ok_or_else(|| truncated("payload", u64::MAX, actual))?;
        if actual < expected {
            let what = if actual < HEADER_LEN as u64 + meta_len {
                "metadata"
            } else {
                "payload"
            };
            return Err(truncated(what, expected, actual));
        }
        if actual > expected {
            return Err(CoreError::TrailingBytes { expected, actual });
        }
        // From here on every offset below `expected` is in the file.
        let body_len = bytes.len() - CRC_LEN;
        let stored = read_u32(bytes, body_len);
        let computed = crc32fast::hash(&bytes[..body_len]);
        if stored != computed {
            return Err(CoreError::CrcMismatch { stored, computed });
        }
        let mut config_hash = [0u8; 32];
        config_hash.copy_from_slice(&bytes[24..56]);
        let producer = parse_producer(&bytes[56..72])?;
        let meta_end = HEADER_LEN + meta_len as usize;
        let payload_at = payload_at as usize;
        if bytes[meta_end..payload_at].iter().any(|&b| b != 0) {
            return Err(CoreError::BadHeader {
                field: "padding",
                why: "the bytes between metadata and payload must be zero".into(),
            });
        }
        let meta = parse_metadata(&bytes[HEADER_LEN..meta_end])?;
        let table = Table {
            format_minor,
            producer,
            config_hash,
            config: Value::Null,
            axes: Vec::new(),
        };
        table.finish(meta, &bytes[payload_at..payload_at + payload_len as usize])
    }

    /// Read and validate a table file.
    pub fn load(path: &Path) -> Result<Table, CoreError> {
        let bytes = std::fs::read(path).map_err(|source| CoreError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Table::from_bytes(&bytes)
    }

    /// The axis called `name` (`surge`, `sway`, `heave`, `yaw`), if the table has it.
    pub fn axis(&self, name: &str) -> Option<&AxisTable> {
        self.axes.iter().find(|a| a.name == name)
    }

    /// The config hash as 64 lowercase hex characters (as Python's `Config.hash`).
    pub fn config_hash_hex(&self) -> String {
        hex(&self.config_hash)
    }

    fn finish(mut self, meta: Metadata, payload: &[u8]) -> Result<Table, CoreError> {
        if meta.producer != self.producer {
            return Err(CoreError::BadMetadata(format!(
                "producer {:?} differs from the header's {:?}",
                meta.producer, self.producer
            )));
        }
        let header_hex = self.config_hash_hex();
        if meta.config_hash != header_hex {
            return Err(CoreError::BadMetadata(format!(
                "config_hash {:?} differs from the header's {header_hex}",
                meta.config_hash
            )));
        }
        if meta.axes.is_empty() {
            return Err(CoreError::BadMetadata("'axes' is empty".into()));
        }
        for (index, axis) in meta.axes.iter().enumerate() {
            let mut parsed = AxisTable::from_meta(index, axis, payload)?;
            parsed.share_arrays(&self.axes);
            if self.axes.iter().any(|a| a.name == parsed.name) {
                return Err(CoreError::BadMetadata(format!(
                    "duplicate axis name '{}'",
                    parsed.name
                )));
            }
            self.axes.push(parsed);
        }
        self.config = meta.config;
        Ok(self)
    }
}

impl AxisTable {
    /// Whether this axis reads the same region, law and tree arrays in memory as `other`
    /// (equal arrays of axes loaded from one file are kept once: [`Table::from_bytes`]).
    pub fn shares_arrays_with(&self, other: &AxisTable) -> bool {
        Arc::ptr_eq(&self.facets, &other.facets)
            && Arc::ptr_eq(&self.laws, &other.laws)
            && Arc::ptr_eq(&self.tree_hyperplanes, &other.tree_hyperplanes)
            && Arc::ptr_eq(&self.leaf_entries, &other.leaf_entries)
    }

    /// Point each array at the equal array (bit for bit) of an earlier axis, if any: surge
    /// and sway of a symmetric platform have the same law, and one copy halves the memory
    /// and the cold data a tick reads. Nothing is shared between axes of different tables.
    fn share_arrays(&mut self, earlier: &[AxisTable]) {
        macro_rules! share_fields {
            ($e:ident: $($field:ident),*) => {$( share(&mut self.$field, &$e.$field); )*};
        }
        for e in earlier {
            share_fields!(e: region_facet_offsets, facets, laws, region_active_offsets, active,
                tree_hyperplanes, tree_children, leaf_offsets, leaf_regions, box_facets_from,
                leaf_facet_skip, leaf_entries, region_first_rows);
        }
    }

    /// The axis's parametric QP in the standard form (for online-QP baselines and checks).
    pub fn mpqp(&self) -> MpQp<'_> {
        MpQp {
            h: &self.h,
            f_theta: &self.f_theta,
            f: &self.f_lin,
            a: &self.a,
            b: &self.b,
            s: &self.s,
            n_constraints: self.n_constraints,
        }
    }

    /// Facets of region `region`, rows `[a, c]` (meaning `a·θ ≤ c`) flattened, `n_theta + 1` each.
    /// Panics if `region >= n_regions()`.
    pub fn region_facets(&self, region: usize) -> &[f64] {
        let w = self.n_theta + 1;
        let lo = self.region_facet_offsets[region] as usize;
        let hi = self.region_facet_offsets[region + 1] as usize;
        &self.facets[lo * w..hi * w]
    }

    /// Law of region `region`: `n_u` rows `[F_i, g_i]` flattened. Panics if out of range.
    pub fn region_law(&self, region: usize) -> &[f64] {
        let w = self.n_theta + 1;
        &self.laws[region * self.n_u * w..(region + 1) * self.n_u * w]
    }

    /// Optimal active set of region `region` (rows of A). Panics if out of range.
    pub fn region_active_set(&self, region: usize) -> &[u32] {
        let lo = self.region_active_offsets[region] as usize;
        let hi = self.region_active_offsets[region + 1] as usize;
        &self.active[lo..hi]
    }

    /// Number of internal nodes of the point-location tree.
    pub fn n_nodes(&self) -> usize {
        self.tree_children.len() / 2
    }

    /// Number of leaves of the point-location tree.
    pub fn n_leaves(&self) -> usize {
        self.leaf_offsets.len() - 1
    }

    fn from_meta(index: usize, value: &Value, payload: &[u8]) -> Result<AxisTable, CoreError> {
        let mut where_ = format!("axis {index}");
        if let Some(name) = value.get("name").and_then(Value::as_str) {
            where_ = format!("axis '{name}'");
        }
        let meta = AxisMeta::parse(value, &where_)?;
        meta.check_fields(&where_)?;
        let reader = ArrayReader {
            axis: &meta.name,
            arrays: &meta.arrays,
            payload,
        };
        let (n, m, nz, q) = (meta.n_theta, meta.n_u, meta.n_z, meta.n_constraints);
        let (r, nf, nn, nl) = (meta.n_regions, meta.n_facets, meta.n_nodes, meta.n_leaves);
        let mut axis = AxisTable {
            h: reader.f64s("H", &[Some(nz), Some(nz)])?,
            f_theta: reader.f64s("F", &[Some(nz), Some(n)])?,
            f_lin: reader.f64s("f", &[Some(nz)])?,
            a: reader.f64s("A", &[Some(q), Some(nz)])?,
            b: reader.f64s("b", &[Some(q)])?,
            s: reader.f64s("S", &[Some(q), Some(n)])?,
            theta_min: reader.f64s("theta_min", &[Some(n)])?,
            theta_max: reader.f64s("theta_max", &[Some(n)])?,
            region_facet_offsets: reader.u32s("region_facet_offsets", &[Some(r + 1)])?.into(),
            facets: reader.f64s("facets", &[Some(nf), Some(n + 1)])?.into(),
            laws: reader
                .f64s("laws", &[Some(r), Some(m), Some(n + 1)])?
                .into(),
            region_active_offsets: reader.u32s("region_active_offsets", &[Some(r + 1)])?.into(),
            active: reader.u32s("active", &[None])?.into(),
            tree_hyperplanes: reader
                .f64s("tree_hyperplanes", &[Some(nn), Some(n + 1)])?
                .into(),
            tree_children: reader.i32s("tree_children", &[Some(nn), Some(2)])?.into(),
            leaf_offsets: reader.u32s("leaf_offsets", &[Some(nl + 1)])?.into(),
            leaf_regions: reader.u32s("leaf_regions", &[None])?.into(),
            box_facets_from: Arc::from([]),
            leaf_facet_skip: reader.optional_u64s("leaf_facet_skip")?.into(),
            leaf_entries: Arc::from([]),
            region_first_rows: Arc::from([]),
            name: meta.name.clone(),
            model: meta.model.clone(),
            tracked: meta.tracked.clone(),
            tilt: meta.tilt.clone(),
            tilt_sign: meta.tilt_sign,
            sample_time_s: meta.sample_time_s,
            horizon: meta.horizon,
            control_horizon: meta.control_horizon,
            parameter_names: meta.parameter_names.clone(),
            input_names: meta.input_names.clone(),
            n_theta: n,
            n_u: m,
            n_z: nz,
            n_constraints: q,
            tree_depth: 0,
            max_tests: 0,
        };
        reader.check_overlap()?;
        axis.check_structure()?;
        let (depth, max_tests) = axis.tree_stats();
        if (u64::from(depth), u64::from(max_tests)) != (meta.tree_depth, meta.max_tests) {
            return Err(CoreError::BadMetadata(format!(
                "{where_}: tree_depth / max_tests = {} / {}, the tree gives {depth} / {max_tests}",
                meta.tree_depth, meta.max_tests
            )));
        }
        axis.tree_depth = depth;
        axis.max_tests = max_tests;
        axis.derive_index();
        Ok(axis)
    }

    fn bad(&self, name: &str, why: String) -> CoreError {
        CoreError::BadArray {
            axis: self.name.clone(),
            name: name.into(),
            why,
        }
    }

    fn out_of_range(&self, name: &str, index: usize, value: i64, bound: usize) -> CoreError {
        CoreError::IndexOutOfRange {
            axis: self.name.clone(),
            name: name.into(),
            index,
            value,
            bound: bound as u64,
        }
    }

    /// Everything `locate.rs` relies on: box, offsets, index ranges, a proper tree.
    fn check_structure(&self) -> Result<(), CoreError> {
        for i in 0..self.n_theta {
            if self.theta_min[i] > self.theta_max[i] {
                return Err(self.bad(
                    "theta_min",
                    format!(
                        "theta_min[{i}] = {:?} > theta_max[{i}] = {:?}",
                        self.theta_min[i], self.theta_max[i]
                    ),
                ));
            }
        }
        let w = self.n_theta + 1;
        self.check_offsets(
            "region_facet_offsets",
            &self.region_facet_offsets,
            "facets",
            self.facets.len() / w,
            false,
        )?;
        self.check_offsets(
            "region_active_offsets",
            &self.region_active_offsets,
            "active",
            self.active.len(),
            false,
        )?;
        self.check_offsets(
            "leaf_offsets",
            &self.leaf_offsets,
            "leaf_regions",
            self.leaf_regions.len(),
            true,
        )?;
        self.check_index("active", &self.active, self.n_constraints)?;
        self.check_index("leaf_regions", &self.leaf_regions, self.n_regions())?;
        self.check_skip()?;
        self.check_tree()
    }

    /// `leaf_facet_skip` is empty or one mask per `leaf_regions` entry, each naming only
    /// facets its region has.
    fn check_skip(&self) -> Result<(), CoreError> {
        let name = "leaf_facet_skip";
        if self.leaf_facet_skip.is_empty() {
            return Ok(());
        }
        if self.leaf_facet_skip.len() != self.leaf_regions.len() {
            return Err(self.bad(
                name,
                format!(
                    "{} masks, expected 0 or one per leaf_regions entry ({})",
                    self.leaf_facet_skip.len(),
                    self.leaf_regions.len()
                ),
            ));
        }
        for (k, (&mask, &r)) in self
            .leaf_facet_skip
            .iter()
            .zip(self.leaf_regions.iter())
            .enumerate()
        {
            let r = r as usize;
            let count = self.region_facet_offsets[r + 1] - self.region_facet_offsets[r];
            if count < 64 && mask >> count != 0 {
                return Err(self.bad(
                    name,
                    format!("mask {k} = {mask:#x} names a facet region {r} does not have ({count} facets)"),
                ));
            }
        }
        Ok(())
    }

    fn check_offsets(
        &self,
        name: &str,
        offsets: &[u32],
        target: &str,
        rows: usize,
        nonempty: bool,
    ) -> Result<(), CoreError> {
        if offsets[0] != 0 {
            return Err(self.bad(name, format!("starts at {}, expected 0", offsets[0])));
        }
        for (i, pair) in offsets.windows(2).enumerate() {
            let ok = if nonempty {
                pair[1] > pair[0]
            } else {
                pair[1] >= pair[0]
            };
            if !ok {
                let kind = if nonempty {
                    "strictly increasing (every leaf non-empty)"
                } else {
                    "monotone"
                };
                return Err(self.bad(
                    name,
                    format!("not {kind}: [{i}] = {}, [{}] = {}", pair[0], i + 1, pair[1]),
                ));
            }
        }
        let last = offsets[offsets.len() - 1] as usize;
        if last != rows {
            return Err(self.bad(
                name,
                format!("ends at {last} but '{target}' has {rows} rows"),
            ));
        }
        Ok(())
    }

    fn check_index(&self, name: &str, values: &[u32], bound: usize) -> Result<(), CoreError> {
        match values.iter().position(|&v| v as usize >= bound) {
            Some(i) => Err(self.out_of_range(name, i, i64::from(values[i]), bound)),
            None => Ok(()),
        }
    }

    /// A proper binary tree rooted at node 0: children in range, every node except the root
    /// and every leaf referenced exactly once, every node reachable (hence no cycle).
    fn check_tree(&self) -> Result<(), CoreError> {
        let n_nodes = self.n_nodes();
        let n_leaves = self.n_leaves();
        let name = "tree_children";
        if n_leaves != n_nodes + 1 {
            return Err(self.bad(
                name,
                format!(
                    "n_leaves = {n_leaves} but a binary tree of {n_nodes} nodes has {} leaves",
                    n_nodes + 1
                ),
            ));
        }
        let mut node_refs = vec![0u32; n_nodes];
        let mut leaf_refs = vec![0u32; n_leaves];
        for (i, &c) in self.tree_children.iter().enumerate() {
            if c >= 0 {
                let k = c as usize;
                if k >= n_nodes {
                    return Err(self.out_of_range(name, i, i64::from(c), n_nodes));
                }
                node_refs[k] += 1;
            } else {
                let j = (-(i64::from(c)) - 1) as usize;
                if j >= n_leaves {
                    return Err(self.bad(
                        name,
                        format!(
                            "element {i} = {c} is out of range (leaf code must be >= {})",
                            -(n_leaves as i64)
                        ),
                    ));
                }
                leaf_refs[j] += 1;
            }
        }
        if n_nodes == 0 {
            return Ok(());
        }
        if node_refs[0] != 0 {
            return Err(self.bad(name, "points back to the root node 0".into()));
        }
        if let Some(k) = (1..n_nodes).find(|&k| node_refs[k] != 1) {
            return Err(self.bad(
                name,
                format!("node {k} has {} parents, expected exactly 1", node_refs[k]),
            ));
        }
        if let Some(j) = (0..n_leaves).find(|&j| leaf_refs[j] != 1) {
            return Err(self.bad(
                name,
                format!("leaf {j} is referenced {} times, expected 1", leaf_refs[j]),
            ));
        }
        // Every node has exactly one parent and the root none: the nodes form a tree plus
        // possibly cycles detached from the root. A traversal from the root finds those.
        let mut seen = vec![false; n_nodes];
        let mut stack = vec![0usize];
        while let Some(k) = stack.pop() {
            if seen[k] {
                return Err(self.bad(name, format!("node {k} is reached twice")));
            }
            seen[k] = true;
            for &c in &self.tree_children[2 * k..2 * k + 2] {
                if c >= 0 {
                    stack.push(c as usize);
                }
            }
        }
        if let Some(k) = seen.iter().position(|s| !s) {
            return Err(self.bad(
                name,
                format!("node {k} is not reachable from the root (cycle)"),
            ));
        }
        Ok(())
    }

    /// Derive the search index of the point location (module `index`) from the checked
    /// arrays.
    pub(crate) fn derive_index(&mut self) {
        self.box_facets_from = index::trailing_box_facets(
            &self.theta_min,
            &self.theta_max,
            &self.region_facet_offsets,
            &self.facets,
        )
        .into();
        self.leaf_entries = index::candidates(
            &self.leaf_regions,
            &self.leaf_facet_skip,
            &self.region_facet_offsets,
            &self.box_facets_from,
        )
        .into();
        self.region_first_rows =
            index::first_rows(self.n_theta, &self.region_facet_offsets, &self.facets).into();
    }

    /// Number of critical regions.
    pub fn n_regions(&self) -> usize {
        self.region_facet_offsets.len() - 1
    }

    /// (tree depth, max tests) exactly as `mca_server.table_check.tree_stats`: the deepest
    /// root-to-leaf path in hyperplane tests, and the worst case over leaves of that leaf's
    /// depth plus every facet of its candidate regions. Requires a checked tree.
    fn tree_stats(&self) -> (u32, u32) {
        let leaf_cost = |leaf: usize| -> u64 {
            let lo = self.leaf_offsets[leaf] as usize;
            let hi = self.leaf_offsets[leaf + 1] as usize;
            self.leaf_regions[lo..hi]
                .iter()
                .map(|&r| {
                    let r = r as usize;
                    u64::from(self.region_facet_offsets[r + 1] - self.region_facet_offsets[r])
                })
                .sum()
        };
        if self.n_nodes() == 0 {
            return (0, leaf_cost(0) as u32);
        }
        let (mut depth_max, mut worst) = (0u64, 0u64);
        let mut stack = vec![(0usize, 1u64)];
        while let Some((k, depth)) = stack.pop() {
            for &c in &self.tree_children[2 * k..2 * k + 2] {
                if c >= 0 {
                    stack.push((c as usize, depth + 1));
                } else {
                    let leaf = (-(i64::from(c)) - 1) as usize;
                    depth_max = depth_max.max(depth);
                    worst = worst.max(depth + leaf_cost(leaf));
                }
            }
        }
        (depth_max as u32, worst as u32)
    }
}

fn truncated(what: &'static str, expected: u64, actual: u64) -> CoreError {
    CoreError::Truncated {
        what,
        expected,
        actual,
    }
}

fn align8(n: u64) -> u64 {
    n.div_ceil(8) * 8
}

/// `mine` becomes `theirs` if they hold the same bits (so `-0.0` and `0.0` differ).
fn share<T: SameBits>(mine: &mut Arc<[T]>, theirs: &Arc<[T]>) {
    if !Arc::ptr_eq(mine, theirs)
        && mine.len() == theirs.len()
        && mine.iter().zip(theirs.iter()).all(|(a, b)| a.same_bits(b))
    {
        *mine = Arc::clone(theirs);
    }
}

/// Bitwise equality of the arrays' elements.
trait SameBits {
    fn same_bits(&self, other: &Self) -> bool;
}

impl SameBits for f64 {
    fn same_bits(&self, other: &Self) -> bool {
        self.to_bits() == other.to_bits()
    }
}

macro_rules! same_bits_by_eq {
    ($($t:ty),*) => {$(
        impl SameBits for $t {
            fn same_bits(&self, other: &Self) -> bool {
                self == other
            }
        }
    )*};
}

same_bits_by_eq!(u32, i32, u64, Candidate);

fn read_u16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

fn read_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn read_u64(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}

fn hex(bytes: &[u8]) -> String {
    const DIGITS: &[u8; 16] = b"0123456789abcdef";
    bytes
        .iter()
        .flat_map(|&b| {
            [
                char::from(DIGITS[usize::from(b >> 4)]),
                char::from(DIGITS[usize::from(b & 15)]),
            ]
        })
        .collect()
}
