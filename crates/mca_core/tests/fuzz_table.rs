//! Fuzzing of the table reader: byte flips, truncations, extensions, metadata edits and forged
//! hashes of a valid table. `Table::from_bytes` never panics, every refusal is a `CoreError`,
//! and every table it accepts carries a config that hashes to its header's hash: no edited
//! config gets past it. Seeded; `PROPTEST_CASES` cases per property (proptest's default 256
//! in the suite; `make fuzz` runs 100 000 per property).

mod writer;

use std::sync::OnceLock;

use mca_core::table::{config_hash, Table};
use mca_core::CoreError;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use serde_json::{json, Value};
use writer::{assemble, fix_crc, heave, parts};

fn config() -> Config {
    Config {
        rng_seed: RngSeed::Fixed(0x6675_7a7a_5f74_6162),
        failure_persistence: None,
        ..Config::default()
    }
}

/// The config embedded in the fuzzed table: limits like the real ones.
fn embedded() -> Value {
    json!({
        "translation": {"heave": {"position_m": 0.25, "velocity_m_s": 0.5,
                                  "acceleration_m_s2": 4.0}},
        "engine": {"tick_rate_hz": 1000.0},
        "service": {"prefix": "mca", "rig": "rig1"},
    })
}

fn valid() -> &'static [u8] {
    static VALID: OnceLock<Vec<u8>> = OnceLock::new();
    VALID.get_or_init(|| assemble(&parts(&[heave()], embedded())))
}

/// Whatever the bytes: an error (a `CoreError` by type), or a table whose config is the one
/// its header's hash names.
fn check(bytes: &[u8]) -> Result<Option<CoreError>, TestCaseError> {
    match Table::from_bytes(bytes) {
        Ok(table) => {
            prop_assert_eq!(config_hash(&table.config), table.config_hash);
            Ok(None)
        }
        Err(e) => {
            prop_assert!(!e.to_string().is_empty());
            Ok(Some(e))
        }
    }
}

fn flipped(flips: &[(usize, u8)], crc: bool) -> Vec<u8> {
    let mut b = valid().to_vec();
    for &(at, mask) in flips {
        let i = at % b.len();
        b[i] ^= mask;
    }
    if crc {
        fix_crc(&mut b);
    }
    b
}

/// Any JSON value of a few levels, for metadata and config edits.
fn json_value() -> impl Strategy<Value = Value> {
    let leaf = prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::Bool),
        any::<i64>().prop_map(|x| json!(x)),
        any::<f64>()
            .prop_filter("finite", |x| x.is_finite())
            .prop_map(|x| json!(x)),
        "[a-zé😀_]{0,8}".prop_map(Value::String),
    ];
    leaf.prop_recursive(3, 16, 4, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..4).prop_map(Value::Array),
            prop::collection::btree_map("[a-z_]{1,6}", inner, 0..4)
                .prop_map(|m| Value::Object(m.into_iter().collect())),
        ]
    })
}

/// Replace the value at a path of keys (object keys, or array indices modulo the length; a
/// key an object lacks leads into one of its keys, by the key's length).
fn set(root: &mut Value, path: &[String], value: Value) {
    let mut at = root;
    for (depth, key) in path.iter().enumerate() {
        let last = depth + 1 == path.len();
        match at {
            Value::Object(map) if last => {
                map.insert(key.clone(), value);
                return;
            }
            Value::Object(map) if !map.is_empty() => {
                // an absent key leads into one of the present ones (the edit always lands)
                let present = map.contains_key(key);
                let i = key.len() % map.len();
                let name = if present {
                    key.clone()
                } else {
                    map.keys().nth(i).cloned().unwrap_or_default()
                };
                match map.get_mut(&name) {
                    Some(next) => at = next,
                    None => return,
                }
            }
            Value::Array(items) if !items.is_empty() => {
                let i = key.len() % items.len();
                if last {
                    items[i] = value;
                    return;
                }
                at = &mut items[i];
            }
            _ => return,
        }
    }
}

fn meta_path() -> impl Strategy<Value = Vec<String>> {
    let keys = prop::sample::select(vec![
        "config",
        "axes",
        "arrays",
        "shape",
        "offset",
        "dtype",
        "n_regions",
        "n_facets",
        "n_theta",
        "tree_depth",
        "max_tests",
        "translation",
        "heave",
        "velocity_m_s",
        "H",
        "facets",
        "tree_children",
        "leaf_regions",
        "name",
        "producer",
        "config_hash",
        "x",
    ]);
    prop::collection::vec(keys.prop_map(String::from), 1..6)
}

proptest! {
    #![proptest_config(config())]

    /// Flipped bytes with the CRC left as it was: refused (or, rarely, the flip undone).
    #[test]
    fn flips_with_the_crc_left(flips in prop::collection::vec((any::<usize>(), 1u8..=255), 1..8)) {
        check(&flipped(&flips, false))?;
    }

    /// Flipped bytes with the CRC recomputed (a forger's file): the checks behind the CRC
    /// hold, and no accepted table breaks its header's hash.
    #[test]
    fn flips_with_the_crc_fixed(flips in prop::collection::vec((any::<usize>(), 1u8..=255), 1..8)) {
        check(&flipped(&flips, true))?;
    }

    /// Cut short, or extended with bytes, with or without a fixed CRC.
    #[test]
    fn truncated_or_extended(
        keep in any::<prop::sample::Index>(),
        tail in prop::collection::vec(any::<u8>(), 0..64),
        crc in any::<bool>(),
    ) {
        let mut b = valid()[..keep.index(valid().len() + 1)].to_vec();
        b.extend_from_slice(&tail);
        if crc && b.len() >= 4 {
            fix_crc(&mut b);
        }
        prop_assert!(check(&b)?.is_some() || b == valid());
    }

    /// The metadata edited anywhere (a forger's tool): written with a correct layout and CRC.
    #[test]
    fn metadata_edited(path in meta_path(), value in json_value()) {
        let mut p = parts(&[heave()], embedded());
        set(&mut p.meta, &path, value);
        check(&assemble(&p))?;
    }

    /// The embedded config edited with the header's hash left as it was: always refused,
    /// by the hash check; with the hash recomputed, accepted.
    #[test]
    fn forged_config(which in 0usize..6, value in json_value()) {
        let mut config = embedded();
        match which {
            0..=2 => {
                let limit = ["position_m", "velocity_m_s", "acceleration_m_s2"][which];
                config["translation"]["heave"][limit] = value;
            }
            3 => config["engine"]["tick_rate_hz"] = value,
            4 => config["service"]["rig"] = value,
            _ => config["extra"] = value,
        }
        prop_assume!(config != embedded());
        let mut p = parts(&[heave()], embedded());
        p.meta["config"] = config.clone();
        let e = check(&assemble(&p))?;
        prop_assert!(
            matches!(&e, Some(CoreError::BadMetadata(m)) if m.contains("config hash mismatch")),
            "{:?}", e
        );
        let honest = parts(&[heave()], config);
        prop_assert!(check(&assemble(&honest))?.is_none());
    }
}
