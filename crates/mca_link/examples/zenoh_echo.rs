//! The floor under `mca probe`'s latency: a zenoh echo with nothing in between.
//!
//!     zenoh_echo CONFIG.json5 [FIFO_PRIORITY]
//!
//! Opens a session from the JSON5 config (the server's, as `mca serve` would), puts every
//! payload received on `mca-floor/ping` back on `mca-floor/pong` from the subscriber's
//! callback with the hot streams' QoS (express, BLOCK, REAL_TIME), and raises its threads
//! to SCHED_FIFO like the server's data plane when a priority is given. Prints `ready`,
//! runs until its standard input closes. `tools/zenoh_floor.py` drives it.

use std::io::{BufRead, Write};

use zenoh::qos::{CongestionControl, Priority};
use zenoh::Wait;

fn main() -> Result<(), zenoh::Error> {
    let args: Vec<String> = std::env::args().collect();
    let Some(config_path) = args.get(1) else {
        return Err("usage: zenoh_echo CONFIG.json5 [FIFO_PRIORITY]".into());
    };
    let priority: i32 = args.get(2).map_or(Ok(0), |s| s.parse())?;
    let config = zenoh::Config::from_json5(&std::fs::read_to_string(config_path)?)?;
    let session = zenoh::open(config).wait()?;
    let publisher = session
        .declare_publisher("mca-floor/pong")
        .congestion_control(CongestionControl::Block)
        .priority(Priority::RealTime)
        .express(true)
        .wait()?;
    let _subscriber = session
        .declare_subscriber("mca-floor/ping")
        .callback(move |sample| {
            // an echo that cannot be put is a lost pong: the ping counts it
            let _ = publisher
                .put(sample.payload().to_bytes().into_owned())
                .wait();
        })
        .wait()?;
    if priority > 0 {
        let me = mca_link::rt::current_tid();
        for tid in mca_link::rt::thread_ids().into_iter().filter(|&t| t != me) {
            if let Err(errno) = mca_link::rt::raise_thread(tid, priority) {
                eprintln!("zenoh_echo: SCHED_FIFO refused (errno {errno})");
                break;
            }
        }
    }
    println!("ready");
    std::io::stdout().flush()?;
    for line in std::io::stdin().lock().lines() {
        line?;
    }
    Ok(())
}
