//! `Table::from_bytes` on corrupted files: one corruption per check, each reaching its own
//! error variant with a message naming what is wrong.

mod writer;

use mca_core::table::Table;
use mca_core::CoreError;
use serde_json::{json, Value};
use writer::{assemble, assemble_raw, bad_array_msg, encode, err, fix_crc, heave, parts};
use writer::{synthetic, with_axis_meta, AxisArrays, Synth};

#[test]
fn header_errors() {
    let good = encode(&[heave()]);

    let mut b = good.clone();
    b[1] = b'X';
    assert!(
        matches!(err(&b), CoreError::BadMagic { .. }),
        "{:?}",
        err(&b)
    );
    assert!(matches!(err(b"PK\x03\x04"), CoreError::BadMagic { .. }));
    assert!(matches!(
        err(&good[..5]),
        CoreError::Truncated { what: "header", .. }
    ));
    assert!(matches!(
        err(&good[..40]),
        CoreError::Truncated { what: "header", .. }
    ));

    let mut b = good.clone();
    b[8] = 2;
    let e = err(&b);
    assert!(
        matches!(e, CoreError::UnsupportedVersion { major: 2 }),
        "{e:?}"
    );
    assert!(e.to_string().contains("2.x"), "{e}");

    let e = err(&good[..good.len() - 1]);
    let CoreError::Truncated {
        expected, actual, ..
    } = e
    else {
        panic!("expected Truncated, got {e:?}")
    };
    assert_eq!(
        (expected, actual),
        (good.len() as u64, good.len() as u64 - 1)
    );
    assert!(matches!(
        err(&good[..100]),
        CoreError::Truncated {
            what: "metadata",
            ..
        }
    ));

    let mut b = good.clone();
    b.push(0);
    assert!(
        matches!(err(&b), CoreError::TrailingBytes { .. }),
        "{:?}",
        err(&b)
    );

    // payload_len pointing far past the end (and overflowing) is truncation, not a panic.
    let mut b = good.clone();
    b[16..24].copy_from_slice(&u64::MAX.to_le_bytes());
    assert!(matches!(err(&b), CoreError::Truncated { .. }));

    let mut b = good.clone();
    let at = b.len() - 20; // inside the payload
    b[at] ^= 0x40;
    let e = err(&b);
    assert!(matches!(e, CoreError::CrcMismatch { .. }), "{e:?}");
    let mut b = good.clone();
    let n = b.len();
    b[n - 1] ^= 1; // the CRC itself
    assert!(matches!(err(&b), CoreError::CrcMismatch { .. }));

    let mut b = good.clone();
    b[57] = 0xC3; // non-ASCII producer, CRC made valid
    fix_crc(&mut b);
    let e = err(&b);
    assert!(
        matches!(
            e,
            CoreError::BadHeader {
                field: "producer",
                ..
            }
        ),
        "{e:?}"
    );

    let mut p = parts(&[heave()], json!({}));
    p.producer = b"mca\0x".to_vec(); // NUL inside
    assert!(matches!(
        err(&assemble(&p)),
        CoreError::BadHeader {
            field: "producer",
            ..
        }
    ));

    // Non-zero padding between metadata and payload.
    let p = parts(&[heave()], json!({}));
    let meta = serde_json::to_vec(&p.meta).expect("json");
    let mut meta_padded = meta.clone();
    while (72 + meta_padded.len()) % 8 != 7 {
        meta_padded.push(b' '); // whitespace keeps the JSON valid
    }
    let mut b = assemble_raw(&p, &meta_padded);
    let pad_at = 72 + meta_padded.len();
    b[pad_at] = 1;
    fix_crc(&mut b);
    let e = err(&b);
    assert!(
        matches!(
            e,
            CoreError::BadHeader {
                field: "padding",
                ..
            }
        ),
        "{e:?}"
    );
}

#[test]
fn metadata_errors_name_the_key() {
    let h = heave();
    let p = parts(std::slice::from_ref(&h), json!({}));
    let msg = |b: Vec<u8>| match Table::from_bytes(&b) {
        Err(e @ CoreError::BadMetadata(_)) => e.to_string(),
        Err(e) => panic!("expected BadMetadata, got {e:?}"),
        Ok(_) => panic!("accepted"),
    };
    assert!(msg(assemble_raw(&p, b"{not json")).contains("JSON"));
    assert!(msg(assemble_raw(&p, b"[1, 2]")).contains("not an object"));
    assert!(msg(assemble_raw(&p, b"\xff\xfe")).contains("UTF-8"));
    for key in ["producer", "config_hash", "config", "axes"] {
        let mut q = p.clone();
        q.meta.as_object_mut().expect("object").remove(key);
        assert!(msg(assemble(&q)).contains(key), "{key}");
    }
    let mut q = p.clone();
    q.meta["axes"] = json!([]);
    assert!(msg(assemble(&q)).contains("empty"));
    let mut q = p.clone();
    q.meta["producer"] = json!("other 1.0");
    assert!(msg(assemble(&q)).contains("producer"));
    let mut q = p.clone();
    q.meta["config_hash"] = json!("00".repeat(32));
    assert!(msg(assemble(&q)).contains("config_hash"));

    let dup = assemble(&parts(&[h.clone(), h.clone()], json!({})));
    assert!(msg(dup).contains("duplicate axis name 'heave'"));

    let cases: Vec<(&str, Value, &str)> = vec![
        ("n_theta", json!(4), "n_theta / n_u"),
        ("n_regions", json!(-1), "n_regions"),
        ("horizon", json!(2.5), "horizon"),
        ("model", json!("3dof"), "model"),
        ("name", json!("pitch"), "name"),
        ("tracked", json!("force"), "tracked"),
        ("tilt", json!("roll"), "tilt"),
        ("tilt_sign", json!(0.5), "tilt_sign"),
        ("sample_time_s", json!(0.0), "sample_time_s"),
        ("control_horizon", json!(6), "control_horizon"),
        ("input_names", json!(["u0", "u0"]), "input_names"),
        ("tree_depth", json!(99), "tree_depth / max_tests"),
        ("max_tests", json!(1), "tree_depth / max_tests"),
        ("n_z", json!(0), "n_z"),
    ];
    for (key, value, needle) in cases {
        let m = msg(with_axis_meta(&h, |m| m[key] = value));
        let axis = if key == "name" {
            "axis 'pitch'"
        } else {
            "axis 'heave'"
        };
        assert!(m.contains(needle) && m.contains(axis), "{key}: {m}");
    }
    let m = msg(with_axis_meta(&h, |m| {
        m.as_object_mut().expect("object").remove("arrays");
    }));
    assert!(m.contains("arrays"), "{m}");
    let mut zero_regions = h.clone();
    zero_regions.region_facet_offsets = vec![0];
    zero_regions.laws.clear();
    zero_regions.region_active_offsets = vec![0];
    assert!(msg(encode(&[zero_regions])).contains("no region"));
}

#[test]
fn array_layout_errors() {
    let h = heave();
    let e = err(&with_axis_meta(&h, |m| {
        m["arrays"].as_object_mut().expect("object").remove("laws");
    }));
    assert!(
        matches!(&e, CoreError::MissingArray { axis, name } if axis == "heave" && name == "laws"),
        "{e:?}"
    );

    let m = bad_array_msg(&err(&with_axis_meta(&h, |m| {
        m["arrays"]["facets"]["dtype"] = json!("f32")
    })));
    assert!(m.contains("`facets`") && m.contains("dtype"), "{m}");
    let m = bad_array_msg(&err(&with_axis_meta(&h, |m| {
        m["arrays"]["H"]["shape"] = json!([2, 3])
    })));
    assert!(m.contains("`H`") && m.contains("shape"), "{m}");
    let m = bad_array_msg(&err(&with_axis_meta(&h, |m| {
        m["arrays"]["laws"]["shape"] = json!([1])
    })));
    assert!(m.contains("shape"), "{m}");
    let m = bad_array_msg(&err(&with_axis_meta(&h, |m| {
        m["arrays"]["b"]["offset"] = json!(4)
    })));
    assert!(m.contains("multiple of 8"), "{m}");
    let m = bad_array_msg(&err(&with_axis_meta(&h, |m| {
        m["arrays"]["leaf_regions"]["offset"] = json!(1u64 << 40)
    })));
    assert!(m.contains("out of bounds"), "{m}");
    let m = bad_array_msg(&err(&with_axis_meta(&h, |m| {
        m["arrays"]["active"]["shape"] = json!([u64::MAX / 2])
    })));
    assert!(m.contains("out of bounds"), "{m}");
    let m = bad_array_msg(&err(&with_axis_meta(&h, |m| {
        let off = m["arrays"]["H"]["offset"].clone();
        m["arrays"]["F"]["offset"] = off;
    })));
    assert!(m.contains("overlaps"), "{m}");

    let mut nan = h.clone();
    nan.laws[5] = f64::NAN;
    let e = err(&encode(&[nan]));
    assert!(
        matches!(&e, CoreError::NonFinite { name, index: 5, .. } if name == "laws"),
        "{e:?}"
    );
    let mut inf = h.clone();
    inf.theta_max[1] = f64::INFINITY;
    assert!(matches!(err(&encode(&[inf])), CoreError::NonFinite { .. }));
}

#[test]
fn structure_errors() {
    let h = heave();

    let mut x = h.clone();
    x.theta_min[0] = 4.0;
    assert!(bad_array_msg(&err(&encode(&[x]))).contains("theta_min[0]"));

    let mut x = h.clone();
    x.region_facet_offsets.swap(1, 2);
    assert!(bad_array_msg(&err(&encode(&[x]))).contains("monotone"));
    let mut x = h.clone();
    x.region_facet_offsets[0] = 1;
    assert!(bad_array_msg(&err(&encode(&[x]))).contains("starts at 1"));
    let mut x = h.clone();
    *x.region_active_offsets.last_mut().expect("non-empty") += 1;
    assert!(bad_array_msg(&err(&encode(&[x]))).contains("ends at"));

    // An empty leaf: two equal leaf offsets (the last leaf's regions moved to the previous).
    let mut x = h.clone();
    let nl = x.leaf_offsets.len();
    x.leaf_offsets[nl - 2] = x.leaf_offsets[nl - 1];
    assert!(bad_array_msg(&err(&encode(&[x]))).contains("every leaf non-empty"));

    let mut x = h.clone();
    x.leaf_regions[0] = x.n_regions() as u32;
    let e = err(&encode(&[x]));
    assert!(
        matches!(&e, CoreError::IndexOutOfRange { name, index: 0, .. } if name == "leaf_regions"),
        "{e:?}"
    );
    let mut x = h.clone();
    x.active[0] = x.n_constraints as u32;
    assert!(matches!(
        err(&encode(&[x])),
        CoreError::IndexOutOfRange { .. }
    ));

    let mut x = h.clone();
    x.tree_children[1] = x.n_nodes() as i32;
    assert!(matches!(
        err(&encode(&[x])),
        CoreError::IndexOutOfRange { .. }
    ));
    let mut x = h.clone();
    x.tree_children[1] = -(x.n_leaves() as i32) - 1;
    assert!(bad_array_msg(&err(&encode(&[x]))).contains("leaf code"));

    // Tree shape: node pointing back to the root, a node with two parents, a detached
    // cycle, a leaf referenced twice, the wrong number of leaves.
    let mut x = h.clone();
    x.tree_children[2] = 0;
    assert!(bad_array_msg(&err(&encode(&[x]))).contains("root"));
    let mut x = h.clone();
    let child = *x.tree_children.iter().find(|&&c| c > 0).expect("depth > 1");
    let leaf_slot = x
        .tree_children
        .iter()
        .position(|&c| c < 0)
        .expect("has a leaf");
    x.tree_children[leaf_slot] = child; // `child` now has two parents
    assert!(bad_array_msg(&err(&encode(&[x]))).contains("has 2 parents"));
    let mut x = h.clone();
    let leaf_slots: Vec<usize> = (0..x.tree_children.len())
        .filter(|&i| x.tree_children[i] < 0)
        .collect();
    x.tree_children[leaf_slots[1]] = x.tree_children[leaf_slots[0]];
    assert!(bad_array_msg(&err(&encode(&[x]))).contains("expected 1"));
    let mut x = h.clone();
    x.leaf_offsets
        .push(*x.leaf_offsets.last().expect("non-empty") + 1);
    x.leaf_regions.push(0);
    assert!(bad_array_msg(&err(&encode(&[x]))).contains("n_leaves"));
    let m = bad_array_msg(&err(&encode(&[detached_cycle()])));
    assert!(
        m.contains("not reachable") || m.contains("reached twice"),
        "{m}"
    );
}

/// A 3-node tree where nodes 1 and 2 point at each other and the root owns all leaves:
/// every node has one parent and the root none, yet nodes 1 and 2 form a cycle.
fn detached_cycle() -> AxisArrays {
    let mut x = synthetic(Synth {
        n_theta: 3,
        n_u: 1,
        depth: 0,
        p_coarse: 0.0,
        gap: 0.0,
        seed: 1,
    });
    let w = x.n_theta() + 1;
    x.tree_hyperplanes = vec![0.0; 3 * w];
    for k in 0..3 {
        x.tree_hyperplanes[k * w] = 1.0;
    }
    // Root: two leaves; node 1 → [node 2, leaf 2]; node 2 → [node 1, leaf 3].
    x.tree_children = vec![-1, -2, 2, -3, 1, -4];
    x.leaf_offsets = vec![0, 1, 2, 3, 4];
    x.leaf_regions = vec![0, 1, 0, 1];
    x
}
