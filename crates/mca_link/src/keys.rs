//! The key expressions of one rig (docs/protocol.md §1), all under `<prefix>/<rig>/`.

/// The keys of one rig; `prefix` and `rig` are checked by the Python config.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RigKeys {
    pub vehicle_motion: String,
    pub platform_command: String,
    /// A hexapod's actuator set-points.
    pub platform_actuators: String,
    pub status: String,
    pub control: String,
    pub config: String,
    pub alive: String,
}

impl RigKeys {
    pub fn new(prefix: &str, rig: &str) -> RigKeys {
        let base = format!("{prefix}/{rig}");
        RigKeys {
            vehicle_motion: format!("{base}/vehicle/motion"),
            platform_command: format!("{base}/platform/command"),
            platform_actuators: format!("{base}/platform/actuators"),
            status: format!("{base}/status"),
            control: format!("{base}/control"),
            config: format!("{base}/config"),
            alive: format!("{base}/alive"),
        }
    }
}
