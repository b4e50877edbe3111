//! One axis of a table: its arrays as loaded, their accessors, and the sharing of equal
//! arrays between the axes of one file.

use std::sync::Arc;

use serde_json::Value;

use super::arrays::ArrayReader;
use super::meta::{AxisMeta, AxisMpc};
use crate::index::{self, Candidate};
use crate::CoreError;

/// The model of an axis's table (metadata `model`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelDofs {
    /// `2dof`: linear DOF plus tilt coordination, θ = (pos, vel, tilt, tilt rate, ref).
    TwoDof,
    /// `1dof`: the linear DOF alone, θ = (pos, vel, ref).
    OneDof,
}

/// What the axis's reference tracks (metadata `tracked`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tracked {
    /// `specific_force` (m/s²): surge, sway, heave.
    SpecificForce,
    /// `rate` (rad/s): yaw.
    Rate,
}

/// The platform rotation a 2-DOF axis tilts (metadata `tilt`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tilt {
    /// `pitch` (surge).
    Pitch,
    /// `roll` (sway).
    Roll,
}

impl ModelDofs {
    /// From a name [`AxisMeta::check_fields`] accepted (`1dof` unless `2dof`).
    fn checked(name: &str) -> ModelDofs {
        if name == "2dof" {
            ModelDofs::TwoDof
        } else {
            ModelDofs::OneDof
        }
    }

    /// The metadata string: `2dof` | `1dof`.
    pub fn name(self) -> &'static str {
        match self {
            ModelDofs::TwoDof => "2dof",
            ModelDofs::OneDof => "1dof",
        }
    }
}

impl Tracked {
    /// From a name [`AxisMeta::check_fields`] accepted (`rate` unless `specific_force`).
    fn checked(name: &str) -> Tracked {
        if name == "specific_force" {
            Tracked::SpecificForce
        } else {
            Tracked::Rate
        }
    }

    /// The metadata string: `specific_force` | `rate`.
    pub fn name(self) -> &'static str {
        match self {
            Tracked::SpecificForce => "specific_force",
            Tracked::Rate => "rate",
        }
    }
}

impl Tilt {
    /// From a name [`AxisMeta::check_fields`] accepted.
    fn checked(name: &str) -> Option<Tilt> {
        match name {
            "pitch" => Some(Tilt::Pitch),
            "roll" => Some(Tilt::Roll),
            _ => None,
        }
    }

    /// The metadata string: `pitch` | `roll`.
    pub fn name(self) -> &'static str {
        match self {
            Tilt::Pitch => "pitch",
            Tilt::Roll => "roll",
        }
    }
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
    pub model: ModelDofs,
    /// `specific_force` | `rate`.
    pub tracked: Tracked,
    /// `pitch` | `roll` | `None` (1-DOF).
    pub tilt: Option<Tilt>,
    /// Platform tilt angle = `tilt_sign` × model tilt.
    pub tilt_sign: f64,
    /// The MPC the table solves: its step, horizons and the names of θ and u.
    pub mpc: AxisMpc,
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
    /// Per facet row, where its list in `neighbours` starts (`n_facets + 1` entries), or
    /// empty: the table has no neighbour lists and the core locates with the tree alone
    /// (format 1.2).
    pub(crate) neighbour_offsets: Arc<[u32]>,
    /// The regions across each facet row (`walk.rs`), the lists one after the other.
    pub(crate) neighbours: Arc<[u32]>,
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
    pub(super) fn share_arrays(&mut self, earlier: &[AxisTable]) {
        macro_rules! share_fields {
            ($e:ident: $($field:ident),*) => {$( share(&mut self.$field, &$e.$field); )*};
        }
        for e in earlier {
            share_fields!(e: region_facet_offsets, facets, laws, region_active_offsets, active,
                tree_hyperplanes, tree_children, leaf_offsets, leaf_regions, box_facets_from,
                leaf_facet_skip, leaf_entries, region_first_rows, neighbour_offsets, neighbours);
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

    pub(super) fn from_meta(
        index: usize,
        value: &Value,
        payload: &[u8],
    ) -> Result<AxisTable, CoreError> {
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
            neighbour_offsets: reader.optional_u32s("neighbour_offsets")?.into(),
            neighbours: reader.optional_u32s("neighbours")?.into(),
            leaf_entries: Arc::from([]),
            region_first_rows: Arc::from([]),
            name: meta.name.clone(),
            model: ModelDofs::checked(&meta.model),
            tracked: Tracked::checked(&meta.tracked),
            tilt: meta.tilt.as_deref().and_then(Tilt::checked),
            tilt_sign: meta.tilt_sign,
            mpc: meta.mpc.clone(),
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
