//! Loading and validation of `.mcat` region tables (see docs/table-format.md).
//!
//! [`Table::from_bytes`] performs every check of the format document (and the same structural
//! checks as the Python reader `mca_server.table_io`), so that the hot path in `locate.rs`
//! can index the flat arrays without further checks: every index it follows has been
//! verified to be in range and the tree is a proper binary tree rooted at node 0.
//! Loading allocates; nothing after it does.

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::Value;

use crate::CoreError;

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
    pub(crate) region_facet_offsets: Vec<u32>,
    pub(crate) facets: Vec<f64>,
    pub(crate) laws: Vec<f64>,
    pub(crate) region_active_offsets: Vec<u32>,
    pub(crate) active: Vec<u32>,
    pub(crate) tree_hyperplanes: Vec<f64>,
    pub(crate) tree_children: Vec<i32>,
    pub(crate) leaf_offsets: Vec<u32>,
    pub(crate) leaf_regions: Vec<u32>,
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
            let parsed = AxisTable::from_meta(index, axis, payload)?;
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
            region_facet_offsets: reader.u32s("region_facet_offsets", &[Some(r + 1)])?,
            facets: reader.f64s("facets", &[Some(nf), Some(n + 1)])?,
            laws: reader.f64s("laws", &[Some(r), Some(m), Some(n + 1)])?,
            region_active_offsets: reader.u32s("region_active_offsets", &[Some(r + 1)])?,
            active: reader.u32s("active", &[None])?,
            tree_hyperplanes: reader.f64s("tree_hyperplanes", &[Some(nn), Some(n + 1)])?,
            tree_children: reader.i32s("tree_children", &[Some(nn), Some(2)])?,
            leaf_offsets: reader.u32s("leaf_offsets", &[Some(nl + 1)])?,
            leaf_regions: reader.u32s("leaf_regions", &[None])?,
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
        self.check_tree()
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

/// The top level of the metadata JSON.
struct Metadata {
    producer: String,
    config_hash: String,
    config: Value,
    axes: Vec<Value>,
}

/// The metadata of one axis (unknown keys are ignored: newer minors add keys).
struct AxisMeta {
    name: String,
    model: String,
    tracked: String,
    tilt: Option<String>,
    tilt_sign: f64,
    sample_time_s: f64,
    horizon: u32,
    control_horizon: u32,
    parameter_names: Vec<String>,
    input_names: Vec<String>,
    n_theta: usize,
    n_u: usize,
    n_z: usize,
    n_constraints: usize,
    n_regions: usize,
    n_facets: usize,
    n_nodes: usize,
    n_leaves: usize,
    tree_depth: u64,
    max_tests: u64,
    arrays: BTreeMap<String, ArrayMeta>,
}

struct ArrayMeta {
    offset: u64,
    dtype: String,
    shape: Vec<u64>,
}

/// Typed access to the keys of a JSON object; every error names `where_` and the key.
struct Fields<'v> {
    map: &'v serde_json::Map<String, Value>,
    where_: &'v str,
}

impl<'v> Fields<'v> {
    fn new(value: &'v Value, where_: &'v str) -> Result<Fields<'v>, CoreError> {
        match value {
            Value::Object(map) => Ok(Fields { map, where_ }),
            _ => Err(CoreError::BadMetadata(format!("{where_} is not an object"))),
        }
    }

    fn fail<T>(&self, key: &str, want: &str) -> Result<T, CoreError> {
        Err(CoreError::BadMetadata(format!(
            "{}: key '{key}' missing or not {want} ({})",
            self.where_,
            self.map.get(key).map_or("absent".into(), Value::to_string)
        )))
    }

    fn value(&self, key: &str, want: &str) -> Result<&'v Value, CoreError> {
        match self.map.get(key) {
            Some(v) => Ok(v),
            None => self.fail(key, want),
        }
    }

    fn string(&self, key: &str) -> Result<String, CoreError> {
        match self.value(key, "a string")? {
            Value::String(s) => Ok(s.clone()),
            _ => self.fail(key, "a string"),
        }
    }

    fn opt_string(&self, key: &str) -> Result<Option<String>, CoreError> {
        match self.value(key, "a string or null")? {
            Value::String(s) => Ok(Some(s.clone())),
            Value::Null => Ok(None),
            _ => self.fail(key, "a string or null"),
        }
    }

    fn number(&self, key: &str) -> Result<f64, CoreError> {
        match self.value(key, "a number")?.as_f64() {
            Some(x) => Ok(x),
            None => self.fail(key, "a number"),
        }
    }

    fn count(&self, key: &str) -> Result<u64, CoreError> {
        match self.value(key, "a count")?.as_u64() {
            Some(x) => Ok(x),
            None => self.fail(key, "a count (non-negative integer)"),
        }
    }

    fn small(&self, key: &str) -> Result<u32, CoreError> {
        match u32::try_from(self.count(key)?) {
            Ok(x) => Ok(x),
            Err(_) => self.fail(key, "a count below 2^32"),
        }
    }

    fn strings(&self, key: &str) -> Result<Vec<String>, CoreError> {
        let want = "a list of strings";
        let Value::Array(items) = self.value(key, want)? else {
            return self.fail(key, want);
        };
        items
            .iter()
            .map(|v| match v {
                Value::String(s) => Ok(s.clone()),
                _ => self.fail(key, want),
            })
            .collect()
    }

    fn counts(&self, key: &str) -> Result<Vec<u64>, CoreError> {
        let want = "a list of counts";
        let Value::Array(items) = self.value(key, want)? else {
            return self.fail(key, want);
        };
        items
            .iter()
            .map(|v| v.as_u64().map_or_else(|| self.fail(key, want), Ok))
            .collect()
    }
}

impl AxisMeta {
    fn parse(value: &Value, where_: &str) -> Result<AxisMeta, CoreError> {
        let f = Fields::new(value, where_)?;
        let usize_of = |key: &str| -> Result<usize, CoreError> {
            usize::try_from(f.small(key)?).or_else(|_| f.fail(key, "a count"))
        };
        let arrays_where = format!("{where_}: 'arrays'");
        let arrays_value = f.value("arrays", "an object")?;
        let arrays_fields = Fields::new(arrays_value, &arrays_where)?;
        let mut arrays = BTreeMap::new();
        for (name, spec) in arrays_fields.map {
            let spec_where = format!("{where_}: array '{name}'");
            let g = Fields::new(spec, &spec_where)?;
            arrays.insert(
                name.clone(),
                ArrayMeta {
                    offset: g.count("offset")?,
                    dtype: g.string("dtype")?,
                    shape: g.counts("shape")?,
                },
            );
        }
        Ok(AxisMeta {
            name: f.string("name")?,
            model: f.string("model")?,
            tracked: f.string("tracked")?,
            tilt: f.opt_string("tilt")?,
            tilt_sign: f.number("tilt_sign")?,
            sample_time_s: f.number("sample_time_s")?,
            horizon: f.small("horizon")?,
            control_horizon: f.small("control_horizon")?,
            parameter_names: f.strings("parameter_names")?,
            input_names: f.strings("input_names")?,
            n_theta: usize_of("n_theta")?,
            n_u: usize_of("n_u")?,
            n_z: usize_of("n_z")?,
            n_constraints: usize_of("n_constraints")?,
            n_regions: usize_of("n_regions")?,
            n_facets: usize_of("n_facets")?,
            n_nodes: usize_of("n_nodes")?,
            n_leaves: usize_of("n_leaves")?,
            tree_depth: f.count("tree_depth")?,
            max_tests: f.count("max_tests")?,
            arrays,
        })
    }

    fn check_fields(&self, where_: &str) -> Result<(), CoreError> {
        let fail = |why: String| Err(CoreError::BadMetadata(format!("{where_}: {why}")));
        if !["surge", "sway", "heave", "yaw"].contains(&self.name.as_str()) {
            return fail(format!(
                "name {:?} is not one of surge, sway, heave, yaw",
                self.name
            ));
        }
        let two_dof = match self.model.as_str() {
            "2dof" => true,
            "1dof" => false,
            other => return fail(format!("model {other:?} is not one of 2dof, 1dof")),
        };
        if !["specific_force", "rate"].contains(&self.tracked.as_str()) {
            return fail(format!(
                "tracked {:?} is not one of specific_force, rate",
                self.tracked
            ));
        }
        let tilt_ok = match self.tilt.as_deref() {
            None => !two_dof,
            Some("pitch") | Some("roll") => two_dof,
            Some(_) => false,
        };
        if !tilt_ok {
            return fail(format!(
                "tilt {:?} does not fit model {:?}",
                self.tilt, self.model
            ));
        }
        let sign_ok =
            self.tilt_sign == 1.0 || self.tilt_sign == -1.0 || (!two_dof && self.tilt_sign == 0.0);
        if !sign_ok {
            return fail(format!(
                "tilt_sign {:?} is not -1 or 1 (or 0 for 1dof)",
                self.tilt_sign
            ));
        }
        if !(self.sample_time_s.is_finite() && self.sample_time_s > 0.0) {
            return fail(format!("sample_time_s {:?} is not > 0", self.sample_time_s));
        }
        if !(1 <= self.control_horizon && self.control_horizon <= self.horizon) {
            return fail(format!(
                "control_horizon {} not in [1, horizon = {}]",
                self.control_horizon, self.horizon
            ));
        }
        for (what, names) in [
            ("parameter_names", &self.parameter_names),
            ("input_names", &self.input_names),
        ] {
            let distinct = names
                .iter()
                .enumerate()
                .all(|(i, s)| !s.is_empty() && !names[..i].contains(s));
            if names.is_empty() || !distinct {
                return fail(format!(
                    "{what} {names:?} must be distinct non-empty strings"
                ));
            }
        }
        if self.n_theta != self.parameter_names.len() || self.n_u != self.input_names.len() {
            return fail("n_theta / n_u do not match the names".into());
        }
        if self.n_regions < 1 {
            return fail("the table has no region (n_regions = 0)".into());
        }
        if self.n_z < self.n_u {
            return fail(format!("n_z = {} < n_u = {}", self.n_z, self.n_u));
        }
        Ok(())
    }
}

/// Reads the arrays of one axis out of the payload, checking dtype, shape, alignment, bounds
/// and finiteness.
struct ArrayReader<'a> {
    axis: &'a str,
    arrays: &'a BTreeMap<String, ArrayMeta>,
    payload: &'a [u8],
}

const REQUIRED: [(&str, &str); 17] = [
    ("H", "f64"),
    ("F", "f64"),
    ("f", "f64"),
    ("A", "f64"),
    ("b", "f64"),
    ("S", "f64"),
    ("theta_min", "f64"),
    ("theta_max", "f64"),
    ("region_facet_offsets", "u32"),
    ("facets", "f64"),
    ("laws", "f64"),
    ("region_active_offsets", "u32"),
    ("active", "u32"),
    ("tree_hyperplanes", "f64"),
    ("tree_children", "i32"),
    ("leaf_offsets", "u32"),
    ("leaf_regions", "u32"),
];

impl<'a> ArrayReader<'a> {
    fn bad(&self, name: &str, why: String) -> CoreError {
        CoreError::BadArray {
            axis: self.axis.into(),
            name: name.into(),
            why,
        }
    }

    /// The bytes of array `name`; `want` is the expected shape (`None`: any length).
    fn bytes(
        &self,
        name: &str,
        dtype: &str,
        elem: u64,
        want: &[Option<usize>],
    ) -> Result<&'a [u8], CoreError> {
        let spec = self
            .arrays
            .get(name)
            .ok_or_else(|| CoreError::MissingArray {
                axis: self.axis.into(),
                name: name.into(),
            })?;
        if spec.dtype != dtype {
            return Err(self.bad(name, format!("dtype {:?}, expected {dtype:?}", spec.dtype)));
        }
        let shape_ok = spec.shape.len() == want.len()
            && spec
                .shape
                .iter()
                .zip(want)
                .all(|(&s, w)| w.is_none_or(|w| s == w as u64));
        if !shape_ok {
            let want: Vec<String> = want
                .iter()
                .map(|w| w.map_or_else(|| "any".to_string(), |w| w.to_string()))
                .collect();
            return Err(self.bad(
                name,
                format!("shape {:?}, expected [{}]", spec.shape, want.join(", ")),
            ));
        }
        if spec.offset % 8 != 0 {
            return Err(self.bad(
                name,
                format!("offset {} is not a multiple of 8", spec.offset),
            ));
        }
        let nbytes = spec
            .shape
            .iter()
            .try_fold(elem, |acc, &d| acc.checked_mul(d));
        let end = nbytes.and_then(|nb| spec.offset.checked_add(nb));
        match end {
            Some(end) if end <= self.payload.len() as u64 => {
                Ok(&self.payload[spec.offset as usize..end as usize])
            }
            _ => Err(self.bad(
                name,
                format!(
                    "offset {} + size out of bounds of the {}-byte payload",
                    spec.offset,
                    self.payload.len()
                ),
            )),
        }
    }

    fn f64s(&self, name: &str, want: &[Option<usize>]) -> Result<Vec<f64>, CoreError> {
        let raw = self.bytes(name, "f64", 8, want)?;
        let values: Vec<f64> = raw
            .chunks_exact(8)
            .map(|c| {
                let mut b = [0u8; 8];
                b.copy_from_slice(c);
                f64::from_le_bytes(b)
            })
            .collect();
        if let Some(index) = values.iter().position(|v| !v.is_finite()) {
            return Err(CoreError::NonFinite {
                axis: self.axis.into(),
                name: name.into(),
                index,
            });
        }
        Ok(values)
    }

    fn u32s(&self, name: &str, want: &[Option<usize>]) -> Result<Vec<u32>, CoreError> {
        let raw = self.bytes(name, "u32", 4, want)?;
        Ok(raw
            .chunks_exact(4)
            .map(|c| {
                let mut b = [0u8; 4];
                b.copy_from_slice(c);
                u32::from_le_bytes(b)
            })
            .collect())
    }

    fn i32s(&self, name: &str, want: &[Option<usize>]) -> Result<Vec<i32>, CoreError> {
        let raw = self.bytes(name, "i32", 4, want)?;
        Ok(raw
            .chunks_exact(4)
            .map(|c| {
                let mut b = [0u8; 4];
                b.copy_from_slice(c);
                i32::from_le_bytes(b)
            })
            .collect())
    }

    /// No two required (non-empty) arrays share a byte. Call after every array was read.
    fn check_overlap(&self) -> Result<(), CoreError> {
        let mut spans: Vec<(u64, u64, &str)> = Vec::with_capacity(REQUIRED.len());
        for (name, dtype) in REQUIRED {
            let Some(spec) = self.arrays.get(name) else {
                continue;
            };
            let elem = if dtype == "f64" { 8 } else { 4 };
            // Reading succeeded, so the size does not overflow.
            let nbytes: u64 = spec.shape.iter().product::<u64>() * elem;
            if nbytes > 0 {
                spans.push((spec.offset, spec.offset + nbytes, name));
            }
        }
        spans.sort_unstable();
        for pair in spans.windows(2) {
            if pair[1].0 < pair[0].1 {
                return Err(self.bad(
                    pair[1].2,
                    format!("overlaps array '{}' in the payload", pair[0].2),
                ));
            }
        }
        Ok(())
    }
}

fn truncated(what: &'static str, expected: u64, actual: u64) -> CoreError {
    CoreError::Truncated {
        what,
        expected,
        actual,
    }
}

fn parse_producer(raw: &[u8]) -> Result<String, CoreError> {
    let end = raw.iter().rposition(|&b| b != 0).map_or(0, |p| p + 1);
    let text = &raw[..end];
    if text.is_empty() || !text.iter().all(|&c| (0x20..0x7F).contains(&c)) {
        return Err(CoreError::BadHeader {
            field: "producer",
            why: format!("{raw:?} must be printable ASCII, NUL-padded"),
        });
    }
    Ok(text.iter().map(|&c| char::from(c)).collect())
}

fn parse_metadata(raw: &[u8]) -> Result<Metadata, CoreError> {
    let value: Value = serde_json::from_slice(raw)
        .map_err(|e| CoreError::BadMetadata(format!("not valid UTF-8 JSON: {e}")))?;
    let Value::Object(mut map) = value else {
        return Err(CoreError::BadMetadata("the JSON is not an object".into()));
    };
    let mut take = |key: &str, kind: &str, ok: fn(&Value) -> bool| match map.remove(key) {
        Some(v) if ok(&v) => Ok(v),
        _ => Err(CoreError::BadMetadata(format!(
            "key '{key}' missing or not a {kind}"
        ))),
    };
    let producer = take("producer", "string", Value::is_string)?;
    let config_hash = take("config_hash", "string", Value::is_string)?;
    let config = take("config", "object", Value::is_object)?;
    let axes = take("axes", "list", Value::is_array)?;
    let as_string = |v: Value| match v {
        Value::String(s) => s,
        _ => String::new(),
    };
    Ok(Metadata {
        producer: as_string(producer),
        config_hash: as_string(config_hash),
        config,
        axes: match axes {
            Value::Array(a) => a,
            _ => Vec::new(),
        },
    })
}

fn align8(n: u64) -> u64 {
    n.div_ceil(8) * 8
}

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
