//! The link on a real Zenoh session on loopback, with a client session as simulator,
//! platform and operator: inputs reach the engine, every tick's command reaches the
//! platform gap-free, control queries go through the inbox, a full inbox refuses at once.

mod common;

use std::sync::{Arc, Mutex};
use std::time::Duration;

use mca_core::engine::{Engine, EngineConfig};
use mca_core::supervisor::ControlRequest;
use mca_link::queries::QueryKind;
use mca_link::wire::{self, VehicleMotion};
use mca_link::{Link, LinkConfig};
use zenoh::Wait;

fn engine() -> Arc<Engine> {
    common::engine(EngineConfig {
        phase_lock: false,
        ..EngineConfig::default()
    })
}

fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    l.local_addr().expect("addr").port()
}

fn peer(listen: &[String], connect: &[String]) -> String {
    serde_json::json!({
        "mode": "peer",
        "listen": {"endpoints": listen},
        "connect": {"endpoints": connect},
        "scouting": {"multicast": {"enabled": false}},
    })
    .to_string()
}

fn link(endpoint: &str, query_capacity: usize) -> Link {
    let cfg = LinkConfig {
        zenoh_json5: peer(&[endpoint.to_owned()], &[]),
        prefix: "mca".into(),
        rig: "linktest".into(),
        io_priority: 0,
        keep_tids: Vec::new(),
        log_capacity: 1 << 16,
        query_capacity,
        guard: None,
        rest_command_rate_hz: 100.0,
    };
    Link::open(engine(), &cfg).expect("link opens")
}

fn client(endpoint: &str) -> zenoh::Session {
    let conf = zenoh::Config::from_json5(&peer(&[], &[endpoint.to_owned()])).expect("config");
    zenoh::open(conf).wait().expect("client session")
}

#[test]
fn inputs_in_commands_out_and_control_through_the_inbox() {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let link = Arc::new(link(&endpoint, 8));
    let client = client(&endpoint);
    let got: Arc<Mutex<Vec<Vec<u8>>>> = Arc::default();
    let sink = Arc::clone(&got);
    let _sub = client
        .declare_subscriber("mca/linktest/platform/command")
        .callback(move |s| {
            sink.lock()
                .expect("lock")
                .push(s.payload().to_bytes().to_vec());
        })
        .wait()
        .expect("subscriber");
    let publisher = client
        .declare_publisher("mca/linktest/vehicle/motion")
        .wait()
        .expect("publisher");
    link.plane().engine().start().expect("engine starts");
    link.start().expect("link starts");
    std::thread::sleep(Duration::from_millis(300)); // routes settle

    // the operator: one control query, answered by a control-plane thread
    let operator = {
        let link = Arc::clone(&link);
        std::thread::spawn(move || {
            let q = link
                .queries()
                .next(Duration::from_secs(5))
                .expect("a query arrives");
            assert_eq!((q.kind, q.request.as_str()), (QueryKind::Control, "engage"));
            let v = link
                .plane()
                .request(ControlRequest::Engage, Duration::from_secs(2))
                .expect("verdict");
            q.reply(&format!("{{\"ok\": {}, \"tick\": {}}}", v.accepted, v.tick))
                .expect("reply");
        })
    };
    let replies: Vec<_> = client
        .get("mca/linktest/control")
        .payload(" Engage ")
        .timeout(Duration::from_secs(5))
        .wait()
        .expect("get")
        .iter()
        .collect();
    operator.join().expect("operator");
    assert_eq!(replies.len(), 1);
    let text =
        String::from_utf8_lossy(&replies[0].result().expect("ok reply").payload().to_bytes())
            .into_owned();
    assert!(text.contains("\"ok\": true"), "{text}");

    for seq in 1..=200u64 {
        let m = VehicleMotion {
            seq,
            stamp_ns: seq as i64,
            specific_force_m_s2: [0.5, 0.0, 9.81],
            angular_rate_rad_s: [0.0; 3],
        };
        publisher
            .put(wire::encode_vehicle_motion(&m).to_vec())
            .wait()
            .expect("put");
        std::thread::sleep(Duration::from_millis(1));
    }
    publisher.put(b"short".to_vec()).wait().expect("put");
    std::thread::sleep(Duration::from_millis(200));
    link.stop();
    let status = link.plane().engine().status();
    assert_eq!(status.inputs_received, 200);
    assert_eq!(status.counters.accepted, 200);
    assert_eq!(link.plane().counts().malformed, 1);
    let cmds = got.lock().expect("lock").clone();
    assert!(cmds.len() > 300, "{} commands", cmds.len());
    let seqs: Vec<u64> = cmds
        .iter()
        .map(|c| u64::from_le_bytes(c[12..20].try_into().expect("8 bytes")))
        .collect();
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "gap-free");
    let last_input = cmds
        .iter()
        .map(|c| u64::from_le_bytes(c[36..44].try_into().expect("8 bytes")))
        .max();
    assert_eq!(last_input, Some(200), "the last sample was used");
    // idle before the engage: at rest, a heartbeat of one command in 10 ticks (100 Hz)
    let idle_ticks: Vec<u64> = cmds
        .iter()
        .filter(|c| c[5] == 0)
        .map(|c| u64::from_le_bytes(c[20..28].try_into().expect("8 bytes")))
        .collect();
    assert!(idle_ticks.len() >= 2, "{idle_ticks:?}");
    assert!(
        idle_ticks.windows(2).all(|w| w[1] - w[0] == 10),
        "{idle_ticks:?}"
    );
    // nine ticks skipped between two heartbeats the subscriber saw
    let skipped = link.plane().counts().commands_skipped_at_rest;
    assert!(skipped >= 9 * (idle_ticks.len() as u64 - 1), "{skipped}");
}

#[test]
fn a_full_inbox_answers_at_once_with_an_error() {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let link = link(&endpoint, 1);
    let client = client(&endpoint);
    std::thread::sleep(Duration::from_millis(300));
    // nobody takes queries: the first waits in the inbox, the second is refused
    let first = client
        .get("mca/linktest/config")
        .timeout(Duration::from_millis(300))
        .wait()
        .expect("get");
    std::thread::sleep(Duration::from_millis(100));
    let second: Vec<_> = client
        .get("mca/linktest/control")
        .payload("park")
        .timeout(Duration::from_secs(2))
        .wait()
        .expect("get")
        .iter()
        .collect();
    assert_eq!(second.len(), 1);
    let err = second[0].result().expect_err("an error reply");
    assert!(String::from_utf8_lossy(&err.payload().to_bytes()).contains("busy"));
    assert_eq!(link.queries().refused(), 1);
    let waiting = link
        .queries()
        .next(Duration::from_secs(1))
        .expect("the first");
    assert_eq!(waiting.kind, QueryKind::Config);
    waiting.reply("{}").expect("reply");
    drop(waiting); // the query ends when its handle goes
    let answers: Vec<String> = first
        .iter()
        .map(|r| match r.result() {
            Ok(s) => format!("ok {}", String::from_utf8_lossy(&s.payload().to_bytes())),
            Err(e) => format!("err {}", String::from_utf8_lossy(&e.payload().to_bytes())),
        })
        .collect();
    assert_eq!(answers, ["ok {}"]);
    link.stop();
}
