use super::*;

/// 1-D regions on the box [0, 1]: `[0, 0.2]`, `[0.2, 1]` and an empty one (`θ ≤ −1`), each
/// as facet rows `[a, c]`.
fn strips() -> (Vec<f64>, Vec<u32>) {
    let facets = vec![
        1.0, 0.2, // region 0: θ ≤ 0.2
        -1.0, 0.0, //           θ ≥ 0
        -1.0, -0.2, // region 1: θ ≥ 0.2
        1.0, 1.0, //            θ ≤ 1
        1.0, -1.0, // region 2: θ ≤ −1 (holds nothing)
    ];
    (facets, vec![0, 2, 4, 5])
}

fn input<'a>(
    facets: &'a [f64],
    offsets: &'a [u32],
    tree: (&'a [f64], &'a [i32], &'a [u32]),
    leaf_regions: &'a [u32],
) -> OrderInput<'a> {
    OrderInput {
        n_theta: 1,
        facets,
        facet_offsets: offsets,
        theta_min: &[0.0],
        theta_max: &[1.0],
        hyperplanes: tree.0,
        children: tree.1,
        leaf_offsets: tree.2,
        leaf_regions,
    }
}

const N: u32 = 20_000;

#[test]
fn the_candidate_holding_most_samples_comes_first_and_counts_are_exact() {
    let (facets, offsets) = strips();
    let no_tree: (&[f64], &[i32], &[u32]) = (&[], &[], &[0, 3]);
    let x = input(&facets, &offsets, no_tree, &[2, 0, 1]);
    let o = order_candidates(&x, N, 5, 1).unwrap();
    assert_eq!(o.leaf_regions, vec![1, 0, 2]);
    // the same samples counted by hand: θ_k = draw k (n = 1, box [0, 1])
    let left = (0..u64::from(N))
        .filter(|&k| uniform_at(5, k) <= 0.2 + INSIDE_TOL)
        .count() as u64;
    let n = u64::from(N);
    assert_eq!(o.hits, vec![n - left, left, 0]);
    assert!((left as f64 / n as f64 - 0.2).abs() < 0.02, "{left}");
    // in the new order region 1 is scanned first: its θ ≥ 0.2 rejects the samples left of
    // 0.2 (then held by region 0); region 2 is never reached
    let below = (0..n)
        .filter(|&k| 0.2 - uniform_at(5, k) > INSIDE_TOL)
        .count() as u64;
    assert_eq!(o.rejects, vec![0, 0, below, 0, 0]);
    assert!(left - below <= 1);
}

#[test]
fn any_number_of_threads_gives_the_same_order_and_counts() {
    let (facets, offsets) = strips();
    // a split at θ = 0.5: leaf 0 (θ ≤ 0.5) lists 1, 0; leaf 1 lists 2, 1
    let tree: (&[f64], &[i32], &[u32]) = (&[1.0, 0.5], &[-1, -2], &[0, 2, 4]);
    let x = input(&facets, &offsets, tree, &[1, 0, 2, 1]);
    let one = order_candidates(&x, N, 9, 1).unwrap();
    for threads in [2, 3, 7] {
        assert_eq!(order_candidates(&x, N, 9, threads).unwrap(), one);
    }
    assert_eq!(one.leaf_regions, vec![1, 0, 1, 2]); // [0.2, 0.5] before [0, 0.2]
    assert_eq!(one.hits.iter().sum::<u64>(), u64::from(N));
    assert_ne!(order_candidates(&x, N, 10, 1).unwrap().hits, one.hits);
}

#[test]
fn ties_and_leaves_without_samples_keep_the_given_order() {
    let (facets, offsets) = strips();
    // leaf 1 (θ > 5) holds no sample of the box [0, 1]
    let tree: (&[f64], &[i32], &[u32]) = (&[1.0, 5.0], &[-1, -2], &[0, 1, 3]);
    let x = input(&facets, &offsets, tree, &[1, 2, 0]);
    let o = order_candidates(&x, 1000, 1, 2).unwrap();
    assert_eq!(o.leaf_regions, vec![1, 2, 0]);
    assert_eq!(&o.hits[1..], &[0, 0]);
    assert_eq!(
        order_candidates(&x, 0, 1, 2).unwrap().leaf_regions,
        vec![1, 2, 0]
    );
}

#[test]
fn malformed_input_is_named() {
    let (facets, offsets) = strips();
    let no_tree: (&[f64], &[i32], &[u32]) = (&[], &[], &[0, 3]);
    let err = |x: &OrderInput<'_>| order_candidates(x, 10, 0, 1).unwrap_err().to_string();
    let x = input(&facets, &offsets, no_tree, &[0, 1, 3]);
    assert!(err(&x).contains("leaf region 3"), "{}", err(&x));
    let x = input(&facets, &offsets, no_tree, &[0, 1]);
    assert!(
        err(&x).contains("leaf_offsets must rise from 0 to 2"),
        "{}",
        err(&x)
    );
    let x = input(&facets, &[0, 2, 4], no_tree, &[0, 1, 2]);
    assert!(err(&x).contains("facet_offsets must rise"), "{}", err(&x));
    let cycle: (&[f64], &[i32], &[u32]) = (&[1.0, 0.5], &[0, -2], &[0, 1, 3]);
    let x = input(&facets, &offsets, cycle, &[0, 1, 2]);
    assert!(err(&x).contains("cycle"), "{}", err(&x));
    let far: (&[f64], &[i32], &[u32]) = (&[1.0, 0.5], &[-1, -3], &[0, 1, 3]);
    let x = input(&facets, &offsets, far, &[0, 1, 2]);
    assert!(err(&x).contains("child -3"), "{}", err(&x));
    let mut nan = facets.clone();
    nan[1] = f64::NAN;
    let x = input(&nan, &offsets, no_tree, &[0, 1, 2]);
    assert!(err(&x).contains("finite"), "{}", err(&x));
    let x = OrderInput {
        theta_min: &[2.0],
        ..input(&facets, &offsets, no_tree, &[0, 1, 2])
    };
    assert!(err(&x).contains("theta_min <= theta_max"), "{}", err(&x));
}
