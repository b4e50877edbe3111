//! Point location on synthetic partitions (k-d grids of cells cut by random hyperplanes, with
//! hand-built trees): the tree search against an independent reference written from the
//! format document, against the sequential scan, the law, the clamp and the work bound.

mod writer;

use mca_core::locate::INSIDE_TOL;
use mca_core::table::{AxisTable, Table};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use writer::{encode, synthetic, AxisArrays, Rng, Synth};

/// The left-to-right sum of the format document, written independently of `locate.rs`.
fn dot(a: &[f64], t: &[f64]) -> f64 {
    let mut s = a[0] * t[0];
    for i in 1..t.len() {
        s += a[i] * t[i];
    }
    s
}

/// Worst violation `max_j (a_j·θ − c_j)` of region `r`, every facet evaluated.
fn worst_violation(x: &AxisArrays, r: usize, t: &[f64]) -> f64 {
    let n = x.n_theta();
    x.facets_of(r)
        .iter()
        .map(|row| dot(row, t) - row[n])
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Steps 2–4 of docs/table-format.md, without any shortcut: (region, inside).
fn reference_locate(x: &AxisArrays, t: &[f64]) -> (u32, bool) {
    let n = x.n_theta();
    let mut leaf = 0usize;
    if x.n_nodes() > 0 {
        let mut k = 0usize;
        loop {
            let row = &x.tree_hyperplanes[k * (n + 1)..(k + 1) * (n + 1)];
            let child = x.tree_children[2 * k + if dot(row, t) <= row[n] { 0 } else { 1 }];
            if child < 0 {
                leaf = (-(child as i64) - 1) as usize;
                break;
            }
            k = child as usize;
        }
    }
    let candidates =
        &x.leaf_regions[x.leaf_offsets[leaf] as usize..x.leaf_offsets[leaf + 1] as usize];
    let mut best = (u32::MAX, f64::INFINITY);
    for &r in candidates {
        let v = worst_violation(x, r as usize, t);
        if v <= INSIDE_TOL {
            return (r, true);
        }
        if v < best.1 {
            best = (r, v);
        }
    }
    (best.0, false)
}

fn contains(x: &AxisArrays, r: u32, t: &[f64]) -> bool {
    worst_violation(x, r as usize, t) <= INSIDE_TOL
}

fn load(x: &AxisArrays) -> Table {
    Table::from_bytes(&encode(std::slice::from_ref(x))).expect("synthetic table is valid")
}

/// A point of the box, or (one time in four) a point outside it clamped into the box.
fn sample_theta(ax: &AxisTable, rng: &mut Rng) -> Vec<f64> {
    let mut t: Vec<f64> = (0..ax.n_theta)
        .map(|i| {
            let (lo, hi) = (ax.theta_min[i], ax.theta_max[i]);
            let span = hi - lo;
            if rng.below(4) == 0 {
                rng.uniform(lo - span, hi + span)
            } else {
                rng.uniform(lo, hi)
            }
        })
        .collect();
    ax.clamp_to_box(&mut t);
    t
}

fn synth_strategy() -> impl Strategy<Value = Synth> {
    (
        prop_oneof![
            Just((2usize, 1usize)),
            Just((3, 1)),
            Just((5, 2)),
            Just((4, 3))
        ],
        0u32..7,
        0.0f64..0.6,
        prop_oneof![Just(0.0), Just(0.05), Just(0.3)],
        any::<u64>(),
    )
        .prop_map(|((n_theta, n_u), depth, p_coarse, gap, seed)| Synth {
            n_theta,
            n_u,
            depth,
            p_coarse,
            gap,
            seed,
        })
}

fn config() -> Config {
    Config {
        cases: 48,
        rng_seed: RngSeed::Fixed(0x6d63_615f_636f_7265),
        failure_persistence: None,
        ..Config::default()
    }
}

proptest! {
    #![proptest_config(config())]

    /// The tree search gives exactly the reference's region and inside flag (including the
    /// fallback region when gaps leave θ outside every region), the law of that region
    /// bit-for-bit, and never more tests than `max_tests`.
    #[test]
    fn tree_search_matches_the_reference(o in synth_strategy(), point_seed in any::<u64>()) {
        let x = synthetic(o);
        let table = load(&x);
        let ax = &table.axes[0];
        let mut rng = Rng(point_seed);
        let mut u = vec![0.0; ax.n_u];
        let mut u_law = vec![0.0; ax.n_u];
        for _ in 0..200 {
            let t = sample_theta(ax, &mut rng);
            let loc = ax.locate(&t);
            prop_assert_eq!((loc.region, loc.inside), reference_locate(&x, &t), "theta {:?}", t);
            prop_assert!(loc.tests >= 1 && loc.tests <= ax.max_tests, "tests {} > max {}", loc.tests, ax.max_tests);
            prop_assert_eq!(ax.evaluate_into(&t, &mut u), loc);
            ax.law_into(loc.region as usize, &t, &mut u_law);
            let w = x.n_theta() + 1;
            let law = ax.region_law(loc.region as usize);
            for j in 0..ax.n_u {
                let row = &law[j * w..(j + 1) * w];
                let expected = dot(row, &t) + row[w - 1];
                prop_assert_eq!(u[j].to_bits(), expected.to_bits());
                prop_assert_eq!(u_law[j].to_bits(), expected.to_bits());
            }
            if o.gap == 0.0 {
                prop_assert!(loc.inside, "a full partition leaves no gap: {:?}", t);
            }
        }
    }

    /// Tree search and sequential scan agree: both find a region containing θ (the same one
    /// unless θ lies on a shared facet), or both fall back.
    #[test]
    fn tree_search_matches_sequential_scan(o in synth_strategy(), point_seed in any::<u64>()) {
        let x = synthetic(o);
        let table = load(&x);
        let ax = &table.axes[0];
        let mut rng = Rng(point_seed);
        for _ in 0..200 {
            let t = sample_theta(ax, &mut rng);
            let tree = ax.locate(&t);
            let seq = ax.locate_sequential(&t);
            prop_assert_eq!(tree.inside, seq.inside, "theta {:?}", t);
            if tree.inside {
                prop_assert!(tree.region == seq.region
                    || (contains(&x, tree.region, &t) && contains(&x, seq.region, &t)));
            } else {
                // The sequential fallback minimises over all regions, the tree over the leaf.
                let v_seq = worst_violation(&x, seq.region as usize, &t);
                let v_tree = worst_violation(&x, tree.region as usize, &t);
                prop_assert!(v_seq <= v_tree && v_seq > INSIDE_TOL);
            }
            let facets_total = x.facets.len() / (x.n_theta() + 1);
            prop_assert!(seq.tests as usize <= facets_total);
        }
    }
}

#[test]
fn a_point_in_the_middle_of_each_cell_is_found_with_few_tests() {
    // Depth-6 k-d grid in 3-D, full tree: every query costs at most depth + 1 + facets.
    let x = synthetic(Synth {
        n_theta: 3,
        n_u: 1,
        depth: 6,
        p_coarse: 0.0,
        gap: 0.0,
        seed: 11,
    });
    let table = load(&x);
    let ax = &table.axes[0];
    assert_eq!(ax.n_regions(), 128);
    assert!(
        ax.tree_depth == 6 || ax.tree_depth == 7,
        "{}",
        ax.tree_depth
    );
    let mut rng = Rng(3);
    let (mut total, queries) = (0u64, 2000u64);
    for _ in 0..queries {
        let t = sample_theta(ax, &mut rng);
        let loc = ax.locate(&t);
        assert!(loc.inside);
        assert!(contains(&x, loc.region, &t));
        total += u64::from(loc.tests);
    }
    let seq_tests: u64 = (0..200)
        .map(|_| u64::from(ax.locate_sequential(&sample_theta(ax, &mut rng)).tests))
        .sum::<u64>()
        / 200;
    // The tree does a few dozen tests; the scan walks through about half of the regions.
    let mean = total / queries;
    assert!(mean < 30, "mean tests {mean}");
    assert!(
        seq_tests > 3 * mean,
        "mean sequential tests {seq_tests} vs tree {mean}"
    );
}

#[test]
fn a_single_leaf_table_without_nodes_works() {
    // The first seed whose depth-0 partition has no split node (a root leaf).
    let x = (0..64)
        .map(|seed| {
            synthetic(Synth {
                n_theta: 2,
                n_u: 1,
                depth: 0,
                p_coarse: 0.0,
                gap: 0.0,
                seed,
            })
        })
        .find(|x| x.n_nodes() == 0)
        .expect("half of the seeds give a root leaf");
    let table = load(&x);
    let ax = &table.axes[0];
    assert_eq!((ax.tree_depth, ax.n_leaves()), (0, 1));
    let loc = ax.locate(&[0.0, 0.0]);
    assert!(loc.inside && loc.region < 2);
    // 2n box facets + the split: all of the first candidate, and of the second if needed.
    let expected = if loc.region == x.leaf_regions[0] {
        5
    } else {
        10
    };
    assert_eq!(loc.tests, expected);
}

#[test]
fn clamp_and_non_finite_theta() {
    let x = synthetic(Synth {
        n_theta: 3,
        n_u: 1,
        depth: 3,
        p_coarse: 0.0,
        gap: 0.0,
        seed: 5,
    });
    let table = load(&x);
    let ax = &table.axes[0];
    let mut t = [-100.0, 2.5, 100.0];
    ax.clamp_to_box(&mut t);
    assert_eq!(t, [-2.0, 2.5, 3.0]);
    let mut t = [f64::NAN, 0.0, f64::INFINITY];
    ax.clamp_to_box(&mut t);
    assert!(t[0].is_nan(), "NaN must not be turned into a number");
    assert_eq!(t[2], 3.0);
    let mut u = [0.0];
    let loc = ax.evaluate_into(&t, &mut u);
    assert_eq!((loc.region, loc.inside, loc.tests), (0, false, 0));
    assert!(u[0].is_nan());
    assert!(!ax.locate_sequential(&t).inside);
}

#[test]
#[should_panic(expected = "n_theta")]
fn wrong_theta_length_panics_with_a_message() {
    let x = synthetic(Synth {
        n_theta: 3,
        n_u: 1,
        depth: 1,
        p_coarse: 0.0,
        gap: 0.0,
        seed: 5,
    });
    let table = load(&x);
    let _ = table.axes[0].locate(&[0.0, 0.0]);
}

#[test]
fn gaps_exercise_the_fallback_and_it_matches_the_reference() {
    let x = synthetic(Synth {
        n_theta: 5,
        n_u: 2,
        depth: 5,
        p_coarse: 0.3,
        gap: 0.3,
        seed: 21,
    });
    let table = load(&x);
    let ax = &table.axes[0];
    let mut rng = Rng(9);
    let mut fallbacks = 0;
    for _ in 0..2000 {
        let t = sample_theta(ax, &mut rng);
        let loc = ax.locate(&t);
        assert_eq!((loc.region, loc.inside), reference_locate(&x, &t));
        assert!(loc.tests <= ax.max_tests);
        fallbacks += usize::from(!loc.inside);
    }
    assert!(
        fallbacks > 100,
        "only {fallbacks} fallbacks in 2000 queries"
    );
}

/// The sequential scan over more regions than the scan keeps pass-1 positions for (64), with
/// gaps: the candidates past the kept ones take the other path of the fallback; the answer is
/// still exactly the reference's (first containing region, else the least worst violation,
/// the first such on ties) and within one evaluation of every facet.
#[test]
fn sequential_scan_over_thousands_of_regions_matches_the_reference() {
    let x = synthetic(Synth {
        n_theta: 5,
        n_u: 2,
        depth: 11,
        p_coarse: 0.0,
        gap: 0.3,
        seed: 5,
    });
    let table = load(&x);
    let ax = &table.axes[0];
    assert!(ax.n_regions() > 2000, "{} regions", ax.n_regions());
    let all_facets: u32 = (0..ax.n_regions())
        .map(|r| (ax.region_facets(r).len() / (ax.n_theta + 1)) as u32)
        .sum();
    let mut rng = Rng(17);
    let (mut fallbacks, mut late_hits) = (0, 0);
    for _ in 0..3000 {
        let t = sample_theta(ax, &mut rng);
        let seq = ax.locate_sequential(&t);
        let mut best = (u32::MAX, f64::INFINITY);
        let mut expected = None;
        for r in 0..ax.n_regions() {
            let v = worst_violation(&x, r, &t);
            if v <= INSIDE_TOL {
                expected = Some((r as u32, true));
                break;
            }
            if v < best.1 {
                best = (r as u32, v);
            }
        }
        let expected = expected.unwrap_or((best.0, false));
        assert_eq!((seq.region, seq.inside), expected, "theta {t:?}");
        assert!(
            seq.tests <= all_facets,
            "{} tests > {all_facets} facets",
            seq.tests
        );
        fallbacks += usize::from(!seq.inside);
        late_hits += usize::from(seq.region >= 64);
    }
    assert!(fallbacks > 100, "only {fallbacks} fallbacks");
    assert!(
        late_hits > 100,
        "only {late_hits} answers past the kept slots"
    );
}

/// Masks valid by construction for the synthetic partitions: per leaf, the box of its cell
/// from the axis-aligned rows of its path (an outer bound of the cell), and per candidate
/// the axis-aligned facets `a_i·θ_i ≤ c` that hold at the far side of that box.
fn axis_aligned_masks(x: &AxisArrays) -> Vec<u64> {
    let n = x.n_theta();
    let w = n + 1;
    let mut boxes = vec![(x.theta_min.clone(), x.theta_max.clone()); x.n_leaves()];
    let mut stack = vec![(0usize, x.theta_min.clone(), x.theta_max.clone())];
    while let Some((k, lo, hi)) = stack.pop().filter(|_| x.n_nodes() > 0) {
        let row = &x.tree_hyperplanes[k * w..(k + 1) * w];
        let axis = (0..n).filter(|&i| row[i] != 0.0).collect::<Vec<_>>();
        for side in 0..2 {
            let (mut l, mut h) = (lo.clone(), hi.clone());
            if let [i] = axis[..] {
                let bound = row[n] / row[i];
                // left: a_i θ_i ≤ c; right: a_i θ_i > c (either direction of a_i)
                if (side == 0) == (row[i] > 0.0) {
                    h[i] = h[i].min(bound);
                } else {
                    l[i] = l[i].max(bound);
                }
            }
            let child = x.tree_children[2 * k + side];
            if child < 0 {
                boxes[(-(child as i64) - 1) as usize] = (l, h);
            } else {
                stack.push((child as usize, l, h));
            }
        }
    }
    let mut masks = Vec::with_capacity(x.leaf_regions.len());
    for (leaf, (lo, hi)) in boxes.iter().enumerate() {
        let cands =
            &x.leaf_regions[x.leaf_offsets[leaf] as usize..x.leaf_offsets[leaf + 1] as usize];
        for &r in cands {
            let mut mask = 0u64;
            for (j, row) in x.facets_of(r as usize).iter().enumerate().take(64) {
                let nonzero: Vec<usize> = (0..n).filter(|&i| row[i] != 0.0).collect();
                if let [i] = nonzero[..] {
                    let far = if row[i] > 0.0 { hi[i] } else { lo[i] };
                    if row[i] * far - row[n] <= 1e-12 {
                        mask |= 1 << j;
                    }
                }
            }
            masks.push(mask);
        }
    }
    masks
}

/// Tables with `leaf_facet_skip` masks: exactly the reference's answers (which test every
/// facet) for θ inside and outside the box, the same law, fewer hyperplane tests.
#[test]
fn facet_masks_change_no_answer_and_save_tests() {
    for seed in [3, 4, 5] {
        let mut x = synthetic(Synth {
            n_theta: 3,
            n_u: 1,
            depth: 6,
            p_coarse: 0.2,
            gap: 0.2,
            seed,
        });
        let bare = load(&x);
        x.leaf_facet_skip = axis_aligned_masks(&x);
        assert!(
            x.leaf_facet_skip.iter().any(|&m| m != 0),
            "no mask to exercise"
        );
        let masked = load(&x);
        let (a, b) = (&masked.axes[0], &bare.axes[0]);
        let mut rng = Rng(seed + 100);
        let (mut saved, mut fallbacks) = (0u64, 0);
        let (mut u, mut u0) = (vec![0.0; a.n_u], vec![0.0; a.n_u]);
        for _ in 0..3000 {
            let t = sample_theta(a, &mut rng);
            let loc = a.evaluate_into(&t, &mut u);
            let loc0 = b.evaluate_into(&t, &mut u0);
            assert_eq!(
                (loc.region, loc.inside),
                reference_locate(&x, &t),
                "theta {t:?}"
            );
            assert_eq!((loc.region, loc.inside), (loc0.region, loc0.inside));
            assert_eq!(u, u0);
            assert!(loc.tests <= loc0.tests);
            saved += u64::from(loc0.tests - loc.tests);
            fallbacks += usize::from(!loc.inside);
        }
        assert!(saved > 3000, "masks saved only {saved} tests");
        assert!(fallbacks > 30, "only {fallbacks} fallbacks");
    }
}
