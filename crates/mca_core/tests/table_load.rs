//! `Table::from_bytes` / `Table::load`: a faithful round trip of a file written by the
//! test writer (every field, every array, floats bit for bit, shared arrays, unknown keys).
//! The corrupted files are in `table_errors.rs`.

mod writer;

use mca_core::table::Table;
use mca_core::CoreError;
use serde_json::{json, Value};
use writer::{assemble, encode, heave, parts, surge, with_axis_meta, Rng};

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
    assert_eq!(
        table.config_hash,
        mca_core::table::config_hash(&table.config)
    );
    // Python: sha256(json.dumps(config, sort_keys=True, separators=(",", ":")))
    assert_eq!(
        table.config_hash_hex(),
        "75335a14eecba283c50f2be002845d0a0ea1816a3a27aeca6b514575fd8f8148"
    );
    assert_eq!(table.config, json!({"engine": {"tick_rate_hz": 1000}}));
    assert_eq!(table.axes.len(), 2);
    assert!(table.axis("yaw").is_none());
    for src in [&s, &h] {
        let ax = table.axis(&src.name).expect("axis present");
        assert_eq!(ax.model.name(), src.model);
        assert_eq!(ax.tilt.map(|t| t.name()), src.tilt.as_deref());
        assert_eq!(ax.tilt_sign, src.tilt_sign);
        assert_eq!(ax.mpc.sample_time_s, src.mpc.sample_time_s);
        assert_eq!((ax.mpc.horizon, ax.mpc.control_horizon), (5, 2));
        assert_eq!(ax.mpc.parameter_names, src.mpc.parameter_names);
        assert_eq!(ax.mpc.input_names, src.mpc.input_names);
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
    s.mpc.sample_time_s = 0.1 + 0.2;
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
    assert_eq!(ax.mpc.sample_time_s.to_bits(), (0.1f64 + 0.2).to_bits());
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

/// Unknown keys are ignored (docs/table-format.md), in `arrays` too, whatever their value:
/// the Python reader does the same (found by tests/test_fuzz_table.py).
#[test]
fn an_unknown_array_entry_is_ignored() {
    let bytes = with_axis_meta(&heave(), |axis| {
        axis["arrays"]["config"] = Value::Null;
        axis["arrays"]["from_a_newer_minor"] = json!({"offset": 3, "dtype": "f16"});
    });
    Table::from_bytes(&bytes).expect("unknown arrays are ignored");
}

/// `load` reads the header first and refuses a file whose size it does not declare before
/// reading the rest: a valid table extended (sparsely) to 15 GiB is refused at once, not
/// read into memory, and a cut one names the part cut short.
#[test]
fn load_refuses_a_size_the_header_does_not_declare_before_reading_it() {
    let dir = std::env::temp_dir().join(format!("mca_core_table_size_{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let valid = encode(&[heave()]);
    let path = dir.join("huge.mcat");
    let file = std::fs::File::create(&path).expect("create");
    std::io::Write::write_all(&mut &file, &valid).expect("write");
    file.set_len(15 << 30).expect("sparse extension"); // no disk blocks, a 15 GiB size
    let t0 = std::time::Instant::now();
    let e = Table::load(&path).expect_err("trailing bytes");
    assert!(
        matches!(e, CoreError::TrailingBytes { expected, actual: 16_106_127_360 }
            if expected == valid.len() as u64),
        "{e:?}"
    );
    assert!(t0.elapsed().as_secs() < 5, "refused without reading 15 GiB");
    let cut = dir.join("cut.mcat");
    std::fs::write(&cut, &valid[..valid.len() - 9]).expect("write");
    let e = Table::load(&cut).expect_err("truncated");
    assert!(
        matches!(
            e,
            CoreError::Truncated {
                what: "payload",
                ..
            }
        ),
        "{e:?}"
    );
    std::fs::remove_dir_all(&dir).expect("cleanup");
}
