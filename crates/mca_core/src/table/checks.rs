//! The structural checks of one axis that make the hot path panic-free (every index in
//! range, offsets monotone, neighbour lists in range, a proper binary tree rooted at node 0),
//! and the tree statistics
//! the metadata must match.

use super::AxisTable;
use crate::CoreError;

impl AxisTable {
    pub(super) fn bad(&self, name: &str, why: String) -> CoreError {
        CoreError::BadArray {
            axis: self.name.clone(),
            name: name.into(),
            why,
        }
    }

    pub(super) fn out_of_range(
        &self,
        name: &str,
        index: usize,
        value: i64,
        bound: usize,
    ) -> CoreError {
        CoreError::IndexOutOfRange {
            axis: self.name.clone(),
            name: name.into(),
            index,
            value,
            bound: bound as u64,
        }
    }

    /// Everything `locate.rs` relies on: box, offsets, index ranges, a proper tree.
    pub(super) fn check_structure(&self) -> Result<(), CoreError> {
        for i in 0..self.n_theta {
            if self.theta_min[i] > self.theta_max[i] {
                return Err(self.bad(
                    "theta_min",
                    format!(
                        "theta_min[{i}] = {:?} > theta_max[{i}] = {:?}",
                        self.theta_min[i], self.theta_max[i]
                    ),
                ));
            }
        }
        let w = self.n_theta + 1;
        self.check_offsets(
            "region_facet_offsets",
            &self.region_facet_offsets,
            "facets",
            self.facets.len() / w,
            false,
        )?;
        self.check_offsets(
            "region_active_offsets",
            &self.region_active_offsets,
            "active",
            self.active.len(),
            false,
        )?;
        self.check_offsets(
            "leaf_offsets",
            &self.leaf_offsets,
            "leaf_regions",
            self.leaf_regions.len(),
            true,
        )?;
        self.check_index("active", &self.active, self.n_constraints)?;
        self.check_index("leaf_regions", &self.leaf_regions, self.n_regions())?;
        self.check_skip()?;
        self.check_neighbours()?;
        self.check_tree()
    }

    /// The neighbour lists are absent, or one list per facet row with regions in range.
    fn check_neighbours(&self) -> Result<(), CoreError> {
        if self.neighbour_offsets.is_empty() && self.neighbours.is_empty() {
            return Ok(());
        }
        let rows = self.facets.len() / (self.n_theta + 1);
        if self.neighbour_offsets.len() != rows + 1 {
            return Err(self.bad(
                "neighbour_offsets",
                format!(
                    "{} entries, expected one per facet row plus one ({})",
                    self.neighbour_offsets.len(),
                    rows + 1
                ),
            ));
        }
        let n = self.neighbours.len();
        self.check_offsets(
            "neighbour_offsets",
            &self.neighbour_offsets,
            "neighbours",
            n,
            false,
        )?;
        self.check_index("neighbours", &self.neighbours, self.n_regions())
    }

    /// `leaf_facet_skip` is empty or one mask per `leaf_regions` entry, each naming only
    /// facets its region has.
    fn check_skip(&self) -> Result<(), CoreError> {
        let name = "leaf_facet_skip";
        if self.leaf_facet_skip.is_empty() {
            return Ok(());
        }
        if self.leaf_facet_skip.len() != self.leaf_regions.len() {
            return Err(self.bad(
                name,
                format!(
                    "{} masks, expected 0 or one per leaf_regions entry ({})",
                    self.leaf_facet_skip.len(),
                    self.leaf_regions.len()
                ),
            ));
        }
        for (k, (&mask, &r)) in self
            .leaf_facet_skip
            .iter()
            .zip(self.leaf_regions.iter())
            .enumerate()
        {
            let r = r as usize;
            let count = self.region_facet_offsets[r + 1] - self.region_facet_offsets[r];
            if count < 64 && mask >> count != 0 {
                return Err(self.bad(
                    name,
                    format!("mask {k} = {mask:#x} names a facet region {r} does not have ({count} facets)"),
                ));
            }
        }
        Ok(())
    }

    fn check_offsets(
        &self,
        name: &str,
        offsets: &[u32],
        target: &str,
        rows: usize,
        nonempty: bool,
    ) -> Result<(), CoreError> {
        if offsets[0] != 0 {
            return Err(self.bad(name, format!("starts at {}, expected 0", offsets[0])));
        }
        for (i, pair) in offsets.windows(2).enumerate() {
            let ok = if nonempty {
                pair[1] > pair[0]
            } else {
                pair[1] >= pair[0]
            };
            if !ok {
                let kind = if nonempty {
                    "strictly increasing (every leaf non-empty)"
                } else {
                    "monotone"
                };
                return Err(self.bad(
                    name,
                    format!("not {kind}: [{i}] = {}, [{}] = {}", pair[0], i + 1, pair[1]),
                ));
            }
        }
        let last = offsets[offsets.len() - 1] as usize;
        if last != rows {
            return Err(self.bad(
                name,
                format!("ends at {last} but '{target}' has {rows} rows"),
            ));
        }
        Ok(())
    }

    fn check_index(&self, name: &str, values: &[u32], bound: usize) -> Result<(), CoreError> {
        match values.iter().position(|&v| v as usize >= bound) {
            Some(i) => Err(self.out_of_range(name, i, i64::from(values[i]), bound)),
            None => Ok(()),
        }
    }

    /// A proper binary tree rooted at node 0: children in range, every node except the root
    /// and every leaf referenced exactly once, every node reachable (hence no cycle).
    fn check_tree(&self) -> Result<(), CoreError> {
        let n_nodes = self.n_nodes();
        let n_leaves = self.n_leaves();
        let name = "tree_children";
        if n_leaves != n_nodes + 1 {
            return Err(self.bad(
                name,
                format!(
                    "n_leaves = {n_leaves} but a binary tree of {n_nodes} nodes has {} leaves",
                    n_nodes + 1
                ),
            ));
        }
        let mut node_refs = vec![0u32; n_nodes];
        let mut leaf_refs = vec![0u32; n_leaves];
        for (i, &c) in self.tree_children.iter().enumerate() {
            if c >= 0 {
                let k = c as usize;
                if k >= n_nodes {
                    return Err(self.out_of_range(name, i, i64::from(c), n_nodes));
                }
                node_refs[k] += 1;
            } else {
                let j = (-(i64::from(c)) - 1) as usize;
                if j >= n_leaves {
                    return Err(self.bad(
                        name,
                        format!(
                            "element {i} = {c} is out of range (leaf code must be >= {})",
                            -(n_leaves as i64)
                        ),
                    ));
                }
                leaf_refs[j] += 1;
            }
        }
        if n_nodes == 0 {
            return Ok(());
        }
        if node_refs[0] != 0 {
            return Err(self.bad(name, "points back to the root node 0".into()));
        }
        if let Some(k) = (1..n_nodes).find(|&k| node_refs[k] != 1) {
            return Err(self.bad(
                name,
                format!("node {k} has {} parents, expected exactly 1", node_refs[k]),
            ));
        }
        if let Some(j) = (0..n_leaves).find(|&j| leaf_refs[j] != 1) {
            return Err(self.bad(
                name,
                format!("leaf {j} is referenced {} times, expected 1", leaf_refs[j]),
            ));
        }
        // Every node has exactly one parent and the root none: the nodes form a tree plus
        // possibly cycles detached from the root. A traversal from the root finds those.
        let mut seen = vec![false; n_nodes];
        let mut stack = vec![0usize];
        while let Some(k) = stack.pop() {
            if seen[k] {
                return Err(self.bad(name, format!("node {k} is reached twice")));
            }
            seen[k] = true;
            for &c in &self.tree_children[2 * k..2 * k + 2] {
                if c >= 0 {
                    stack.push(c as usize);
                }
            }
        }
        if let Some(k) = seen.iter().position(|s| !s) {
            return Err(self.bad(
                name,
                format!("node {k} is not reachable from the root (cycle)"),
            ));
        }
        Ok(())
    }
    /// (tree depth, max tests) exactly as `mca_server.table.check.tree_stats`: the deepest
    /// root-to-leaf path in hyperplane tests, and the worst case over leaves of that leaf's
    /// depth plus every facet of its candidate regions. Requires a checked tree.
    pub(super) fn tree_stats(&self) -> (u32, u32) {
        let leaf_cost = |leaf: usize| -> u64 {
            let lo = self.leaf_offsets[leaf] as usize;
            let hi = self.leaf_offsets[leaf + 1] as usize;
            self.leaf_regions[lo..hi]
                .iter()
                .map(|&r| {
                    let r = r as usize;
                    u64::from(self.region_facet_offsets[r + 1] - self.region_facet_offsets[r])
                })
                .sum()
        };
        if self.n_nodes() == 0 {
            return (0, leaf_cost(0) as u32);
        }
        let (mut depth_max, mut worst) = (0u64, 0u64);
        let mut stack = vec![(0usize, 1u64)];
        while let Some((k, depth)) = stack.pop() {
            for &c in &self.tree_children[2 * k..2 * k + 2] {
                if c >= 0 {
                    stack.push((c as usize, depth + 1));
                } else {
                    let leaf = (-(i64::from(c)) - 1) as usize;
                    depth_max = depth_max.max(depth);
                    worst = worst.max(depth + leaf_cost(leaf));
                }
            }
        }
        (depth_max as u32, worst as u32)
    }
}
