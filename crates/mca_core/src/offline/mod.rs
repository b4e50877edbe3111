//! What runs offline, at table build time, never in the tick: the point-location tree the
//! builder stores and each leaf's candidate order. Called from Python (`mca build`) through
//! the bindings; uses the online search's dot product so both agree bit for bit.
//!
//! | file | job |
//! |---|---|
//! | `tree_build.rs` | the point-location tree of a table's regions |
//! | `tree_order.rs` | each leaf's candidates in the order queries need them |
//! | `neighbours.rs` | the regions across each facet (the walk's adjacency) |
//! | `splitmix.rs` | the seeded random stream both draw from |

pub mod neighbours;
mod splitmix;
pub mod tree_build;
pub mod tree_order;
