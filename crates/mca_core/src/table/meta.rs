//! The metadata JSON of a table file: top-level keys, per-axis fields (every error names
//! the axis and the key), and the producer field of the header.

use std::collections::BTreeMap;

use serde_json::Value;

use crate::CoreError;

/// The top level of the metadata JSON.
pub(super) struct Metadata {
    pub(super) producer: String,
    pub(super) config_hash: String,
    pub(super) config: Value,
    pub(super) axes: Vec<Value>,
}

/// The metadata of one axis (unknown keys are ignored: newer minors add keys).
pub(super) struct AxisMeta {
    pub(super) name: String,
    pub(super) model: String,
    pub(super) tracked: String,
    pub(super) tilt: Option<String>,
    pub(super) tilt_sign: f64,
    pub(super) mpc: AxisMpc,
    pub(super) n_theta: usize,
    pub(super) n_u: usize,
    pub(super) n_z: usize,
    pub(super) n_constraints: usize,
    pub(super) n_regions: usize,
    pub(super) n_facets: usize,
    pub(super) n_nodes: usize,
    pub(super) n_leaves: usize,
    pub(super) tree_depth: u64,
    pub(super) max_tests: u64,
    pub(super) arrays: BTreeMap<String, ArrayMeta>,
}

/// The MPC an axis's table solves (metadata fields of docs/table-format.md).
#[derive(Clone, Debug, PartialEq)]
pub struct AxisMpc {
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
}

pub(super) struct ArrayMeta {
    pub(super) offset: u64,
    pub(super) dtype: String,
    pub(super) shape: Vec<u64>,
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
    pub(super) fn parse(value: &Value, where_: &str) -> Result<AxisMeta, CoreError> {
        let f = Fields::new(value, where_)?;
        let usize_of = |key: &str| -> Result<usize, CoreError> {
            usize::try_from(f.small(key)?).or_else(|_| f.fail(key, "a count"))
        };
        let arrays_where = format!("{where_}: 'arrays'");
        let arrays_value = f.value("arrays", "an object")?;
        let arrays_fields = Fields::new(arrays_value, &arrays_where)?;
        let mut arrays = BTreeMap::new();
        for (name, spec) in arrays_fields.map {
            if !super::TABLE_ARRAYS.iter().any(|a| a.name == name) {
                continue; // an array of a newer minor version: ignored, as the Python reader
            }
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
            mpc: AxisMpc {
                sample_time_s: f.number("sample_time_s")?,
                horizon: f.small("horizon")?,
                control_horizon: f.small("control_horizon")?,
                parameter_names: f.strings("parameter_names")?,
                input_names: f.strings("input_names")?,
            },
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

    pub(super) fn check_fields(&self, where_: &str) -> Result<(), CoreError> {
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
        if !(self.mpc.sample_time_s.is_finite() && self.mpc.sample_time_s > 0.0) {
            return fail(format!(
                "sample_time_s {:?} is not > 0",
                self.mpc.sample_time_s
            ));
        }
        if !(1 <= self.mpc.control_horizon && self.mpc.control_horizon <= self.mpc.horizon) {
            return fail(format!(
                "control_horizon {} not in [1, horizon = {}]",
                self.mpc.control_horizon, self.mpc.horizon
            ));
        }
        for (what, names) in [
            ("parameter_names", &self.mpc.parameter_names),
            ("input_names", &self.mpc.input_names),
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
        if self.n_theta != self.mpc.parameter_names.len() || self.n_u != self.mpc.input_names.len()
        {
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

pub(super) fn parse_producer(raw: &[u8]) -> Result<String, CoreError> {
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

pub(super) fn parse_metadata(raw: &[u8]) -> Result<Metadata, CoreError> {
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
