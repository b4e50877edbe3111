//! `Table::from_bytes` / `Table::load`: a faithful round trip of a file written by the
//! test writer, and one corrupted file per check, each reaching its own error variant.

mod writer;

use mca_core::table::Table;
use mca_core::CoreError;
use serde_json::{json, Value};
use writer::{assemble, assemble_raw, encode, fix_crc, parts, synthetic, AxisArrays, Rng, Synth};

fn surge() -> AxisArrays {
    synthetic(Synth {
        n_theta: 5,
        n_u: 2,
        depth: 4,
        p_coarse: 0.3,
        gap: 0.0,
        seed: 7,
    })
}

fn heave() -> AxisArrays {
    synthetic(Synth {
        n_theta: 3,
        n_u: 1,
        depth: 3,
        p_coarse: 0.3,
        gap: 0.0,
        seed: 8,
    })
}

fn err(bytes: &[u8]) -> CoreError {
    match Table::from_bytes(bytes) {
        Ok(_) => panic!("a corrupt file was accepted"),
        Err(e) => e,
    }
}

/// Encode after changing the metadata of axis 0 with `edit`.
fn with_axis_meta(ax: &AxisArrays, edit: impl FnOnce(&mut Value)) -> Vec<u8> {
    let mut p = parts(std::slice::from_ref(ax), json!({}));
    edit(&mut p.meta["axes"][0]);
    assemble(&p)
}

fn bad_array_msg(e: &CoreError) -> String {
    match e {
        CoreError::BadArray { .. } => e.to_string(),
        other => panic!("expected BadArray, got {other:?}"),
    }
}

/// Surge and sway of a symmetric platform: the same arrays under two names are kept once in
/// memory and give the same answers; an axis whose facets differ in one bit (−0.0 for 0.0)
/// is not shared, nor are axes with other arrays.
#[test]
fn equal_arrays_of_two_axes_are_kept_once() {
    let s = surge();
    let mut twin = s.clone();
    twin.name = "sway".into();
    twin.tilt = Some("roll".into());
    let table = Table::from_bytes(&encode(&[s.clone(), twin.clone()])).expect("valid file");
    let (a, b) = (table.axis("surge").unwrap(), table.axis("sway").unwrap());
    assert!(b.shares_arrays_with(a) && a.shares_arrays_with(b));
    let mut rng = Rng(3);
    let (mut ua, mut ub) = (vec![0.0; a.n_u], vec![0.0; b.n_u]);
    for _ in 0..1000 {
        let theta: Vec<f64> = (0..a.n_theta).map(|_| rng.uniform(-2.5, 3.5)).collect();
        assert_eq!(
            a.evaluate_into(&theta, &mut ua),
            b.evaluate_into(&theta, &mut ub)
        );
        assert_eq!(ua, ub);
    }
    let zero = twin
        .facets
        .iter()
        .position(|&x| x == 0.0)
        .expect("a zero coefficient");
    twin.facets[zero] = -0.0;
    let table = Table::from_bytes(&encode(&[s, twin])).expect("valid file");
    let (a, b) = (table.axis("surge").unwrap(), table.axis("sway").unwrap());
    assert!(!b.shares_arrays_with(a));
    let heave = Table::from_bytes(&encode(&[surge(), heave()])).expect("valid file");
    assert!(!heave.axes[1].shares_arrays_with(&heave.axes[0]));
}

#[test]
fn round_trip_keeps_every_field_and_array() {
    let (s, h) = (surge(), heave());
    let table = Table::from_bytes(&encode(&[s.clone(), h.clone()])).expect("valid file");
    assert_eq!(table.format_minor, 0);
    assert_eq!(table.producer, writer::PRODUCER);
    assert_eq!(table.config_hash, writer::CONFIG_HASH);
    assert_eq!(table.config_hash_hex(), "a5".repeat(32));
    assert_eq!(table.config, json!({"engine": {"tick_rate_hz": 1000}}));
    assert_eq!(table.axes.len(), 2);
    assert!(table.axis("yaw").is_none());
    for src in [&s, &h] {
        let ax = table.axis(&src.name).expect("axis present");
        assert_eq!(ax.model.name(), src.model);
        assert_eq!(ax.tilt.map(|t| t.name()), src.tilt.as_deref());
        assert_eq!(ax.tilt_sign, src.tilt_sign);
        assert_eq!(ax.sample_time_s, src.sample_time_s);
        assert_eq!((ax.horizon, ax.control_horizon), (5, 2));
        assert_eq!(ax.parameter_names, src.parameter_names);
        assert_eq!(ax.input_names, src.input_names);
        assert_eq!(
            (ax.n_theta, ax.n_u, ax.n_z),
            (src.n_theta(), src.n_u(), src.n_z)
        );
        assert_eq!(ax.theta_min, src.theta_min);
        assert_eq!(ax.theta_max, src.theta_max);
        assert_eq!(ax.n_regions(), src.n_regions());
        assert_eq!(ax.n_nodes(), src.n_nodes());
        assert_eq!(ax.n_leaves(), src.n_leaves());
        let (depth, max_tests) = src.tree_stats();
        assert_eq!(
            (u64::from(ax.tree_depth), u64::from(ax.max_tests)),
            (depth, max_tests)
        );
        for r in 0..src.n_regions() {
            let flat: Vec<f64> = src.facets_of(r).concat();
            assert_eq!(ax.region_facets(r), &flat[..]);
            let w = src.n_theta() + 1;
            let m = src.n_u();
            assert_eq!(ax.region_law(r), &src.laws[r * m * w..(r + 1) * m * w]);
            let (lo, hi) = (
                src.region_active_offsets[r] as usize,
                src.region_active_offsets[r + 1] as usize,
            );
            assert_eq!(ax.region_active_set(r), &src.active[lo..hi]);
        }
        let qp = ax.mpqp();
        assert_eq!(qp.h, &src.h[..]);
        assert_eq!(qp.f_theta, &src.f_theta[..]);
        assert_eq!(qp.f, &src.f[..]);
        assert_eq!(qp.a, &src.a[..]);
        assert_eq!(qp.b, &src.b[..]);
        assert_eq!(qp.s, &src.s[..]);
        assert_eq!(qp.n_constraints, src.n_constraints);
    }
}

#[test]
fn floats_round_trip_bit_exactly_in_arrays_and_metadata() {
    let mut s = surge();
    s.laws[0] = 0.1 + 0.2; // not representable in short decimal
    s.laws[1] = -0.0;
    s.laws[2] = f64::MIN_POSITIVE / 4.0; // subnormal
    s.sample_time_s = 0.1 + 0.2;
    let mut p = parts(&[s], json!({"x": 0.1 + 0.2, "tiny": 5e-324}));
    p.minor = 7; // a newer minor is accepted (additive only)
    let t = Table::from_bytes(&assemble(&p)).expect("valid file");
    let ax = &t.axes[0];
    assert_eq!(ax.region_law(0)[0].to_bits(), (0.1f64 + 0.2).to_bits());
    assert_eq!(ax.region_law(0)[1].to_bits(), (-0.0f64).to_bits());
    assert_eq!(
        ax.region_law(0)[2].to_bits(),
        (f64::MIN_POSITIVE / 4.0).to_bits()
    );
    assert_eq!(ax.sample_time_s.to_bits(), (0.1f64 + 0.2).to_bits());
    assert_eq!(
        t.config["x"].as_f64().map(f64::to_bits),
        Some((0.1f64 + 0.2).to_bits())
    );
    assert_eq!(t.config["tiny"].as_f64(), Some(5e-324));
    assert_eq!(t.format_minor, 7);
}

#[test]
fn unknown_metadata_keys_and_arrays_are_ignored() {
    let s = surge();
    let bytes = with_axis_meta(&s, |m| {
        m["stats"] = json!({"build_s": 1.5});
        m["arrays"]["future_array"] = json!({"offset": 0, "dtype": "f16", "shape": [1]});
    });
    Table::from_bytes(&bytes).expect("additive keys are accepted");
}

#[test]
fn load_reads_a_file_and_names_a_missing_one() {
    let dir = std::env::temp_dir().join(format!("mca_core_table_load_{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("t.mcat");
    std::fs::write(&path, encode(&[heave()])).expect("write");
    assert_eq!(Table::load(&path).expect("loads").axes[0].name, "heave");
    let missing = dir.join("missing.mcat");
    let e = Table::load(&missing).expect_err("no file");
    assert!(matches!(e, CoreError::Io { .. }), "{e:?}");
    assert!(e.to_string().contains("missing.mcat"), "{e}");
    std::fs::remove_dir_all(&dir).expect("cleanup");
}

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
