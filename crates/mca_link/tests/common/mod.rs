//! The engine of the link's tests: washout cueing on the core's test config (no table axes).

use std::sync::Arc;

use mca_core::cueing::{Algorithm, Cueing};
use mca_core::engine::{Engine, EngineConfig};
use mca_core::table::Table;

/// An engine with the given settings (queue capacity, phase lock, waits...).
pub fn engine(config: EngineConfig) -> Arc<Engine> {
    let table = Table {
        format_minor: 0,
        producer: "test".into(),
        config_hash: [0; 32],
        config: serde_json::from_str(include_str!(
            "../../../mca_core/tests/data/default_config.json"
        ))
        .expect("fixture parses"),
        axes: Vec::new(),
    };
    let cueing = Cueing::new(&table, Algorithm::ClassicalWashout, 1e-3, true).expect("cueing");
    Arc::new(Engine::new(cueing, config).expect("engine"))
}
