//! Helpers of the integration tests: a scratch directory and a small channel list.

#![allow(dead_code)] // each test file uses a part

use std::path::PathBuf;

use mca_log::{ChannelSpec, LogSpec, McapLog};

pub const OFFSET_NS: i64 = 1_700_000_000_000_000_000;

/// A fresh directory under the system temp dir, unique per test.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mca_log-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn channel(topic: &str, schema: &str, encoding: &str) -> ChannelSpec {
    ChannelSpec {
        topic: topic.into(),
        schema_name: schema.into(),
        schema_encoding: if encoding == "cdr" {
            "ros2msg".into()
        } else {
            "jsonschema".into()
        },
        schema_data: format!("schema of {schema}").into_bytes(),
        message_encoding: encoding.into(),
    }
}

pub fn spec() -> LogSpec {
    LogSpec::new(
        "mca-test/1",
        "9.9.9",
        OFFSET_NS,
        vec![
            channel("/tick", "mca_msgs/msg/TickTiming", "cdr"),
            channel("/events", "mca.Event", "json"),
        ],
    )
}

/// A log of [`spec`] in a fresh scratch directory named after the test.
pub fn open_log(name: &str) -> (PathBuf, McapLog) {
    let path = scratch(name).join(format!("{name}.mcap"));
    let log = McapLog::create(&path, &spec()).unwrap();
    (path, log)
}
