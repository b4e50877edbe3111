//! Reading the arrays of one axis out of the payload: dtype, shape, alignment, bounds,
//! finiteness and overlap checks.

use std::collections::BTreeMap;

use super::meta::ArrayMeta;
use crate::CoreError;

/// Reads the arrays of one axis out of the payload, checking dtype, shape, alignment, bounds
/// and finiteness.
pub(super) struct ArrayReader<'a> {
    pub(super) axis: &'a str,
    pub(super) arrays: &'a BTreeMap<String, ArrayMeta>,
    pub(super) payload: &'a [u8],
}

/// The little-endian words of `raw` (whose length is a multiple of `N`: `bytes` checked it).
fn words<const N: usize, T>(raw: &[u8], from_le: fn([u8; N]) -> T) -> Vec<T> {
    raw.chunks_exact(N)
        .map(|c| {
            let mut b = [0u8; N];
            b.copy_from_slice(c);
            from_le(b)
        })
        .collect()
}

/// One array of an axis as the format defines it (docs/table-format.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ArraySpec {
    /// The key in the axis's `arrays` metadata.
    pub name: &'static str,
    /// `f64`, `u32`, `i32` or `u64` (little-endian).
    pub dtype: &'static str,
    /// False: a reader accepts it as absent (then empty); added in a later minor version.
    pub required: bool,
}

const fn required(name: &'static str, dtype: &'static str) -> ArraySpec {
    ArraySpec {
        name,
        dtype,
        required: true,
    }
}

const fn optional(name: &'static str, dtype: &'static str) -> ArraySpec {
    ArraySpec {
        name,
        dtype,
        required: false,
    }
}

/// Every array of an axis, in file order; `leaf_facet_skip` (format 1.1) and the neighbour
/// lists (1.2) may be absent.
/// Exported to Python as `_core.TABLE_ARRAYS` and tested against the Python reader's list.
pub const TABLE_ARRAYS: [ArraySpec; 20] = [
    required("H", "f64"),
    required("F", "f64"),
    required("f", "f64"),
    required("A", "f64"),
    required("b", "f64"),
    required("S", "f64"),
    required("theta_min", "f64"),
    required("theta_max", "f64"),
    required("region_facet_offsets", "u32"),
    required("facets", "f64"),
    required("laws", "f64"),
    required("region_active_offsets", "u32"),
    required("active", "u32"),
    required("tree_hyperplanes", "f64"),
    required("tree_children", "i32"),
    required("leaf_offsets", "u32"),
    required("leaf_regions", "u32"),
    optional("leaf_facet_skip", "u64"),
    optional("neighbour_offsets", "u32"),
    optional("neighbours", "u32"),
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

    pub(super) fn f64s(&self, name: &str, want: &[Option<usize>]) -> Result<Vec<f64>, CoreError> {
        let values = words(self.bytes(name, "f64", 8, want)?, f64::from_le_bytes);
        if let Some(index) = values.iter().position(|v| !v.is_finite()) {
            return Err(CoreError::NonFinite {
                axis: self.axis.into(),
                name: name.into(),
                index,
            });
        }
        Ok(values)
    }

    pub(super) fn u32s(&self, name: &str, want: &[Option<usize>]) -> Result<Vec<u32>, CoreError> {
        let raw = self.bytes(name, "u32", 4, want)?;
        Ok(words(raw, u32::from_le_bytes))
    }

    /// A u64 array that may be absent (an empty vector then).
    pub(super) fn optional_u64s(&self, name: &str) -> Result<Vec<u64>, CoreError> {
        self.optional(name, "u64", u64::from_le_bytes)
    }

    /// A u32 array that may be absent (an empty vector then).
    pub(super) fn optional_u32s(&self, name: &str) -> Result<Vec<u32>, CoreError> {
        self.optional(name, "u32", u32::from_le_bytes)
    }

    fn optional<const N: usize, T>(
        &self,
        name: &str,
        dtype: &str,
        from_le: fn([u8; N]) -> T,
    ) -> Result<Vec<T>, CoreError> {
        debug_assert!(TABLE_ARRAYS.iter().any(|a| a.name == name && !a.required));
        if !self.arrays.contains_key(name) {
            return Ok(Vec::new());
        }
        Ok(words(self.bytes(name, dtype, N as u64, &[None])?, from_le))
    }

    pub(super) fn i32s(&self, name: &str, want: &[Option<usize>]) -> Result<Vec<i32>, CoreError> {
        let raw = self.bytes(name, "i32", 4, want)?;
        Ok(words(raw, i32::from_le_bytes))
    }

    /// No two (non-empty) arrays share a byte. Call after every array was read.
    pub(super) fn check_overlap(&self) -> Result<(), CoreError> {
        let mut spans: Vec<(u64, u64, &str)> = Vec::with_capacity(TABLE_ARRAYS.len());
        for ArraySpec { name, dtype, .. } in TABLE_ARRAYS {
            let Some(spec) = self.arrays.get(name) else {
                continue;
            };
            let elem = if matches!(dtype, "f64" | "u64") { 8 } else { 4 };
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
