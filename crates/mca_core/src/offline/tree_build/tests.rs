//! Tests of the offline tree builder on boxes in the plane, with a descent written here.

use super::*;

/// Axis-aligned boxes `[x0, x1] × [y0, y1]` as facet rows and vertices.
struct Boxes {
    facets: Vec<f64>,
    facet_offsets: Vec<u32>,
    vertices: Vec<f64>,
    vertex_offsets: Vec<u32>,
    boxes: Vec<[f64; 4]>,
}

impl Boxes {
    fn new(boxes: Vec<[f64; 4]>) -> Self {
        let (mut facets, mut vertices) = (Vec::new(), Vec::new());
        let (mut facet_offsets, mut vertex_offsets) = (vec![0], vec![0]);
        for &[x0, x1, y0, y1] in &boxes {
            facets.extend_from_slice(&[1.0, 0.0, x1, -1.0, 0.0, -x0, 0.0, 1.0, y1, 0.0, -1.0, -y0]);
            vertices.extend_from_slice(&[x0, y0, x1, y0, x1, y1, x0, y1]);
            facet_offsets.push(facets.len() as u32 / 3);
            vertex_offsets.push(vertices.len() as u32 / 2);
        }
        Boxes {
            facets,
            facet_offsets,
            vertices,
            vertex_offsets,
            boxes,
        }
    }

    fn input(&self) -> TreeInput<'_> {
        TreeInput {
            n_theta: 2,
            facets: &self.facets,
            facet_offsets: &self.facet_offsets,
            vertices: &self.vertices,
            vertex_offsets: &self.vertex_offsets,
        }
    }

    fn contains(&self, r: usize, t: [f64; 2]) -> bool {
        let [x0, x1, y0, y1] = self.boxes[r];
        x0 <= t[0] && t[0] <= x1 && y0 <= t[1] && t[1] <= y1
    }
}

/// A `k × k` grid of unit squares over `[0, k]²`.
fn grid(k: usize) -> Boxes {
    let mut b = Vec::new();
    for i in 0..k {
        for j in 0..k {
            let (x, y) = (i as f64, j as f64);
            b.push([x, x + 1.0, y, y + 1.0]);
        }
    }
    Boxes::new(b)
}

fn params() -> TreeParams {
    TreeParams {
        candidates: 400,
        seed: 7,
        max_depth: 64,
        min_split: 2,
        dup_limit: 1.5,
        big_node: usize::MAX,
        big_dup_limit: 1.5,
    }
}

/// The leaf of θ: go left iff `h·θ ≤ c`.
fn leaf_of(tree: &BuiltTree, t: [f64; 2]) -> usize {
    if tree.children.is_empty() {
        return 0;
    }
    let mut k = 0;
    loop {
        let h = &tree.hyperplanes[3 * k..3 * k + 3];
        let child = tree.children[2 * k + usize::from(h[0] * t[0] + h[1] * t[1] > h[2])];
        if child < 0 {
            return (-child - 1) as usize;
        }
        k = child as usize;
    }
}

fn leaf(tree: &BuiltTree, j: usize) -> &[u32] {
    &tree.leaf_regions[tree.leaf_offsets[j] as usize..tree.leaf_offsets[j + 1] as usize]
}

/// Seeded points in `[lo, hi)²`.
fn points(count: usize, lo: f64, hi: f64, seed: u64) -> Vec<[f64; 2]> {
    let mut rng = SplitMix64(seed);
    (0..count)
        .map(|_| [0, 1].map(|_| lo + (hi - lo) * rng.uniform()))
        .collect()
}

#[test]
fn every_point_finds_its_region_in_its_leaf() {
    let b = grid(16);
    let tree = build_tree(&b.input(), &params()).unwrap();
    assert_eq!(tree.leaf_offsets.len(), tree.leaf_depths.len() + 1);
    assert_eq!(tree.children.len() / 2 + 1, tree.leaf_depths.len());
    let max_leaf = (0..tree.leaf_depths.len())
        .map(|j| leaf(&tree, j).len())
        .max()
        .unwrap();
    // a grid splits without copies: one square per leaf, depth log2(256) = 8
    assert_eq!(max_leaf, 1);
    assert_eq!(tree.leaf_regions.len(), 256);
    assert_eq!(*tree.leaf_depths.iter().max().unwrap(), 8);
    for t in points(5000, 0.0, 16.0, 1) {
        let cands = leaf(&tree, leaf_of(&tree, t));
        assert!(
            cands.iter().any(|&r| b.contains(r as usize, t)),
            "{t:?} is in no candidate of its leaf {cands:?}"
        );
    }
}

#[test]
fn the_same_seed_gives_the_same_tree() {
    let b = overlapping(300, 3);
    let p = TreeParams {
        candidates: 50,
        ..params()
    };
    let one = build_tree(&b.input(), &p).unwrap();
    assert_eq!(one, build_tree(&b.input(), &p).unwrap());
    let other = build_tree(&b.input(), &TreeParams { seed: 8, ..p }).unwrap();
    assert_ne!(
        one.hyperplanes, other.hyperplanes,
        "the sample depends on the seed"
    );
}

/// `count` seeded boxes of sides up to 0.3 in the unit square: they overlap, so every
/// split lists some of them on both sides.
fn overlapping(count: usize, seed: u64) -> Boxes {
    let mut rng = SplitMix64(seed);
    let boxes = (0..count)
        .map(|_| {
            let (x, y) = (rng.uniform(), rng.uniform());
            [x, x + 0.3 * rng.uniform(), y, y + 0.3 * rng.uniform()]
        })
        .collect();
    Boxes::new(boxes)
}

#[test]
fn big_nodes_may_split_with_more_copies() {
    let b = overlapping(400, 5);
    let strict = build_tree(&b.input(), &params()).unwrap();
    let relaxed = build_tree(
        &b.input(),
        &TreeParams {
            big_node: 40,
            big_dup_limit: 3.0,
            ..params()
        },
    )
    .unwrap();
    let stats = |t: &BuiltTree| {
        let sizes: Vec<usize> = (0..t.leaf_depths.len()).map(|j| leaf(t, j).len()).collect();
        (*sizes.iter().max().unwrap(), t.leaf_regions.len())
    };
    let (strict_max, strict_entries) = stats(&strict);
    let (relaxed_max, relaxed_entries) = stats(&relaxed);
    assert!(
        relaxed_max < strict_max && relaxed_entries > strict_entries,
        "max leaf {strict_max} → {relaxed_max}, entries {strict_entries} → {relaxed_entries}"
    );
    for tree in [&strict, &relaxed] {
        for t in points(3000, 0.0, 1.3, 2) {
            let cands = leaf(tree, leaf_of(tree, t));
            for r in 0..b.boxes.len() {
                if b.contains(r, t) {
                    assert!(cands.contains(&(r as u32)), "{t:?}: box {r} not listed");
                }
            }
        }
    }
}

#[test]
fn a_region_without_vertices_is_in_every_leaf() {
    let mut b = grid(4);
    // drop the vertices of square 5
    let (lo, hi) = (b.vertex_offsets[5] as usize, b.vertex_offsets[6] as usize);
    b.vertices.drain(lo * 2..hi * 2);
    for o in &mut b.vertex_offsets[6..] {
        *o -= (hi - lo) as u32;
    }
    let tree = build_tree(&b.input(), &params()).unwrap();
    assert!(tree.leaf_depths.len() > 1);
    for j in 0..tree.leaf_depths.len() {
        assert!(leaf(&tree, j).contains(&5), "leaf {j} lacks square 5");
    }
}

#[test]
fn small_or_deep_nodes_are_leaves() {
    let b = grid(8);
    let one_leaf = build_tree(
        &b.input(),
        &TreeParams {
            min_split: 65,
            ..params()
        },
    )
    .unwrap();
    assert!(one_leaf.children.is_empty() && one_leaf.leaf_regions.len() == 64);
    let shallow = build_tree(
        &b.input(),
        &TreeParams {
            max_depth: 2,
            ..params()
        },
    )
    .unwrap();
    assert_eq!(*shallow.leaf_depths.iter().max().unwrap(), 2);
}

#[test]
fn malformed_input_is_an_error_naming_it() {
    let b = grid(2);
    let err = |x: TreeInput<'_>, p: TreeParams| build_tree(&x, &p).unwrap_err().to_string();
    let offsets = [0, 4, 8, 12, 99];
    let e = err(
        TreeInput {
            facet_offsets: &offsets,
            ..b.input()
        },
        params(),
    );
    assert!(e.contains("facet_offsets must rise from 0 to 16"), "{e}");
    let nan = [f64::NAN; 12];
    let e = err(
        TreeInput {
            facets: &nan,
            facet_offsets: &[0, 4],
            vertex_offsets: &[0, 4],
            vertices: &b.vertices[..8],
            ..b.input()
        },
        params(),
    );
    assert!(e.contains("finite"), "{e}");
    let e = err(
        b.input(),
        TreeParams {
            dup_limit: 0.5,
            ..params()
        },
    );
    assert!(e.contains("dup_limit"), "{e}");
    let e = err(
        TreeInput {
            facet_offsets: &[0],
            vertex_offsets: &[0],
            ..b.input()
        },
        params(),
    );
    assert!(e.contains("no regions"), "{e}");
}
