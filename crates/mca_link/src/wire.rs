//! The CDR (XCDR1, little endian) payloads of docs/protocol.md v1, written and read in place.
//!
//! Every payload is the encapsulation header `00 01 00 00` and a fixed-size body whose fields
//! are aligned to their own size counted from the first body byte; the offsets below are
//! those of the whole payload (header included), as in protocol.md's tables. The same layouts
//! are written by `mca_server.wire.protocol` (Python `struct`); the Python tests compare the
//! two byte for byte.

use mca_core::engine::TickRecord;
use mca_core::kinematics::Actuators;
use mca_core::sample::VehicleSample;

/// CDR_LE encapsulation header.
pub const CDR_HEADER: [u8; 4] = [0, 1, 0, 0];
/// The protocol version written and accepted (first body byte).
pub const VERSION: u8 = 1;
/// `mca_msgs/msg/VehicleMotion`.
pub const VEHICLE_MOTION_SIZE: usize = 76;
/// `mca_msgs/msg/PlatformCommand`.
pub const PLATFORM_COMMAND_SIZE: usize = 196;
/// `mca_msgs/msg/ReceivedMotion` (log only).
pub const RECEIVED_MOTION_SIZE: usize = 92;
/// `mca_msgs/msg/TickTiming` (log only).
pub const TICK_TIMING_SIZE: usize = 106;

/// A decoded `VehicleMotion`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VehicleMotion {
    pub seq: u64,
    pub stamp_ns: i64,
    pub specific_force_m_s2: [f64; 3],
    pub angular_rate_rad_s: [f64; 3],
}

impl VehicleMotion {
    /// The core's sample (sender time in s).
    pub fn sample(&self) -> VehicleSample {
        VehicleSample {
            seq: self.seq,
            t_s: self.stamp_ns as f64 * 1e-9,
            specific_force_m_s2: self.specific_force_m_s2,
            angular_rate_rad_s: self.angular_rate_rad_s,
        }
    }
}

/// Why a payload is not a valid message (the log's `detail` text).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Malformed {
    Size { got: usize, expected: usize },
    Header([u8; 4]),
    Version(u8),
}

impl std::fmt::Display for Malformed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Malformed::Size { got, expected } => {
                write!(
                    f,
                    "VehicleMotion: payload is {got} bytes, expected {expected}"
                )
            }
            Malformed::Header(h) => write!(
                f,
                "VehicleMotion: encapsulation header {:02x} {:02x} {:02x} {:02x} is not CDR_LE (00 01 00 00)",
                h[0], h[1], h[2], h[3]
            ),
            Malformed::Version(v) => write!(
                f,
                "VehicleMotion: version {v} is not supported (expected {VERSION})"
            ),
        }
    }
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut w = [0u8; 8];
    w.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(w)
}

fn f64_at(b: &[u8], at: usize) -> f64 {
    f64::from_bits(u64_at(b, at))
}

fn f64x3_at(b: &[u8], at: usize) -> [f64; 3] {
    [f64_at(b, at), f64_at(b, at + 8), f64_at(b, at + 16)]
}

/// Parse one `VehicleMotion`: the length, the header and the version must be exact.
pub fn decode_vehicle_motion(payload: &[u8]) -> Result<VehicleMotion, Malformed> {
    if payload.len() != VEHICLE_MOTION_SIZE {
        return Err(Malformed::Size {
            got: payload.len(),
            expected: VEHICLE_MOTION_SIZE,
        });
    }
    if payload[..4] != CDR_HEADER {
        let mut h = [0u8; 4];
        h.copy_from_slice(&payload[..4]);
        return Err(Malformed::Header(h));
    }
    if payload[4] != VERSION {
        return Err(Malformed::Version(payload[4]));
    }
    Ok(VehicleMotion {
        seq: u64_at(payload, 12),
        stamp_ns: u64_at(payload, 20) as i64,
        specific_force_m_s2: f64x3_at(payload, 28),
        angular_rate_rad_s: f64x3_at(payload, 52),
    })
}

/// A fixed-size payload being written: header, version, then fields at given offsets.
struct Writer<const N: usize>([u8; N]);

impl<const N: usize> Writer<N> {
    fn new() -> Self {
        let mut b = [0u8; N];
        b[..4].copy_from_slice(&CDR_HEADER);
        b[4] = VERSION;
        Writer(b)
    }
    fn u8(mut self, at: usize, v: u8) -> Self {
        self.0[at] = v;
        self
    }
    fn u64(mut self, at: usize, v: u64) -> Self {
        self.0[at..at + 8].copy_from_slice(&v.to_le_bytes());
        self
    }
    fn f64s(mut self, at: usize, vs: &[f64]) -> Self {
        for (k, v) in vs.iter().enumerate() {
            self.0[at + 8 * k..at + 8 * k + 8].copy_from_slice(&v.to_le_bytes());
        }
        self
    }
}

/// Serialise one `VehicleMotion` (clients, tests).
pub fn encode_vehicle_motion(m: &VehicleMotion) -> [u8; VEHICLE_MOTION_SIZE] {
    Writer::new()
        .u64(12, m.seq)
        .u64(20, m.stamp_ns as u64)
        .f64s(28, &m.specific_force_m_s2)
        .f64s(52, &m.angular_rate_rad_s)
        .0
}

/// The header fields of one `PlatformCommand`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CommandHeader {
    pub state: u8,
    pub seq: u64,
    pub tick: u64,
    /// Unix time at publication (ns).
    pub stamp_ns: i64,
    pub input_seq: u64,
}

/// Serialise one `PlatformCommand` (196 bytes).
pub fn encode_platform_command(h: &CommandHeader, row: &[f64; 19]) -> [u8; PLATFORM_COMMAND_SIZE] {
    Writer::new()
        .u8(5, h.state)
        .u64(12, h.seq)
        .u64(20, h.tick)
        .u64(28, h.stamp_ns as u64)
        .u64(36, h.input_seq)
        .f64s(44, row)
        .0
}

/// Size of an `ActuatorCommand` (docs/protocol.md §2.4).
pub const ACTUATOR_COMMAND_SIZE: usize = 164;

/// Serialise one `ActuatorCommand` (164 bytes): the set-points of a hexapod's six actuators
/// and its rails (`x, y, x_rate, y_rate`), beside the `PlatformCommand` of the same header.
pub fn encode_actuator_command(
    rails: u8,
    h: &CommandHeader,
    actuators: &Actuators,
    rail: &[f64; 4],
) -> [u8; ACTUATOR_COMMAND_SIZE] {
    Writer::new()
        .u8(5, rails)
        .u64(12, h.seq)
        .u64(20, h.tick)
        .u64(28, h.stamp_ns as u64)
        .f64s(36, &actuators.length_m)
        .f64s(84, &actuators.rate_m_s)
        .f64s(132, rail)
        .0
}

/// Serialise one `ReceivedMotion` (92 bytes): a sample as received, with its verdict code.
pub fn encode_received_motion(
    verdict: u8,
    m: &VehicleMotion,
    receive_ns: u64,
    applied_tick: u64,
) -> [u8; RECEIVED_MOTION_SIZE] {
    Writer::new()
        .u8(5, verdict)
        .u64(12, m.seq)
        .u64(20, m.stamp_ns as u64)
        .u64(28, receive_ns)
        .u64(36, applied_tick)
        .f64s(44, &m.specific_force_m_s2)
        .f64s(68, &m.angular_rate_rad_s)
        .0
}

/// Serialise one `TickTiming` (106 bytes) of a tick record published at `publish_ns`.
pub fn encode_tick_timing(rec: &TickRecord, publish_ns: u64) -> [u8; TICK_TIMING_SIZE] {
    let info = &rec.info;
    let t = &rec.timing;
    let inside_mask = info
        .inside
        .iter()
        .enumerate()
        .fold(0u8, |m, (i, &inside)| m | (u8::from(inside) << i));
    let mut w = Writer::new()
        .u8(5, info.state as u8)
        .u8(6, inside_mask)
        .u64(12, info.tick)
        .u64(20, info.input_seq)
        .u64(28, t.deadline_ns)
        .u64(36, t.start_ns)
        .u64(44, t.end_ns)
        .u64(52, rec.input_receive_ns)
        .u64(60, publish_ns)
        .f64s(
            68,
            &[t.lateness_ns() as f64 / 1e3, t.compute_ns() as f64 / 1e3],
        );
    for (k, r) in info.region.iter().enumerate() {
        w.0[84 + 4 * k..88 + 4 * k].copy_from_slice(&r.to_le_bytes());
    }
    w.0[100..104].copy_from_slice(&info.active_bound);
    w.0[104..106].copy_from_slice(&info.tilt_bound);
    w.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// protocol.md §2.3, byte for byte.
    const WORKED_EXAMPLE: &str = "00 01 00 00 01 00 00 00 00 00 00 00 \
        2a 00 00 00 00 00 00 00 00 ca 9a 3b 00 00 00 00 \
        00 00 00 00 00 00 f8 3f 00 00 00 00 00 00 00 00 1f 85 eb 51 b8 9e 23 40 \
        00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 9a 99 99 99 99 99 b9 3f";

    fn hex(s: &str) -> Vec<u8> {
        s.split_whitespace()
            .map(|b| u8::from_str_radix(b, 16).expect("hex"))
            .collect()
    }

    fn example() -> VehicleMotion {
        VehicleMotion {
            seq: 42,
            stamp_ns: 1_000_000_000,
            specific_force_m_s2: [1.5, 0.0, 9.81],
            angular_rate_rad_s: [0.0, 0.0, 0.1],
        }
    }

    #[test]
    fn the_worked_example_decodes_and_encodes_byte_for_byte() {
        let bytes = hex(WORKED_EXAMPLE);
        assert_eq!(bytes.len(), VEHICLE_MOTION_SIZE);
        assert_eq!(decode_vehicle_motion(&bytes), Ok(example()));
        assert_eq!(encode_vehicle_motion(&example()).to_vec(), bytes);
    }

    #[test]
    fn wrong_size_header_or_version_is_malformed() {
        let good = hex(WORKED_EXAMPLE);
        assert_eq!(
            decode_vehicle_motion(&good[..75]),
            Err(Malformed::Size {
                got: 75,
                expected: 76
            })
        );
        let mut long = good.clone();
        long.push(0);
        assert!(matches!(
            decode_vehicle_motion(&long),
            Err(Malformed::Size { got: 77, .. })
        ));
        let mut be = good.clone();
        be[1] = 0; // CDR_BE would be 00 00
        assert_eq!(
            decode_vehicle_motion(&be),
            Err(Malformed::Header([0, 0, 0, 0]))
        );
        let mut v2 = good;
        v2[4] = 2;
        let err = decode_vehicle_motion(&v2).expect_err("version 2");
        assert_eq!(err, Malformed::Version(2));
        assert!(err.to_string().contains("version 2 is not supported"));
    }

    /// A header whose fields all differ.
    fn header() -> CommandHeader {
        CommandHeader {
            state: 2,
            seq: 7,
            tick: 9,
            stamp_ns: -3,
            input_seq: 5,
        }
    }

    #[test]
    fn a_command_puts_each_field_at_its_documented_offset() {
        let mut row = [0.0; 19];
        for (k, v) in row.iter_mut().enumerate() {
            *v = k as f64 + 0.5;
        }
        let h = header();
        let b = encode_platform_command(&h, &row);
        assert_eq!(&b[..6], &[0, 1, 0, 0, 1, 2]);
        assert_eq!(&b[6..12], &[0; 6], "padding is zero");
        assert_eq!(u64_at(&b, 12), 7);
        assert_eq!(u64_at(&b, 20), 9);
        assert_eq!(u64_at(&b, 28) as i64, -3);
        assert_eq!(u64_at(&b, 36), 5);
        for (k, v) in row.iter().enumerate() {
            assert_eq!(f64_at(&b, 44 + 8 * k), *v, "column {k}");
        }
    }

    #[test]
    fn an_actuator_command_puts_each_field_at_its_documented_offset() {
        let h = header();
        let a = Actuators {
            length_m: std::array::from_fn(|i| 1.0 + i as f64),
            rate_m_s: std::array::from_fn(|i| -0.5 * i as f64),
        };
        let b = encode_actuator_command(3, &h, &a, &[0.1, 0.2, 0.3, 0.4]);
        assert_eq!(b.len(), ACTUATOR_COMMAND_SIZE);
        assert_eq!(&b[..6], &[0, 1, 0, 0, 1, 3]);
        assert_eq!(&b[6..12], &[0; 6], "padding is zero");
        assert_eq!((u64_at(&b, 12), u64_at(&b, 20)), (7, 9));
        assert_eq!(u64_at(&b, 28) as i64, -3);
        for i in 0..6 {
            assert_eq!(f64_at(&b, 36 + 8 * i), a.length_m[i]);
            assert_eq!(f64_at(&b, 84 + 8 * i), a.rate_m_s[i]);
        }
        assert_eq!(f64_at(&b, 132), 0.1);
        assert_eq!(f64_at(&b, 156), 0.4);
    }

    #[test]
    fn a_received_motion_and_a_tick_timing_have_their_documented_sizes_and_fields() {
        let r = encode_received_motion(3, &example(), 11, 12);
        assert_eq!(&r[..6], &[0, 1, 0, 0, 1, 3]);
        assert_eq!(
            (u64_at(&r, 12), u64_at(&r, 28), u64_at(&r, 36)),
            (42, 11, 12)
        );
        assert_eq!(f64x3_at(&r, 44), [1.5, 0.0, 9.81]);
        assert_eq!(f64x3_at(&r, 68), [0.0, 0.0, 0.1]);
        let mut rec = TickRecord::default();
        rec.info.tick = 4;
        rec.info.region = [-1, 2, 3, 4];
        rec.info.inside = [true, false, true, false];
        rec.timing.deadline_ns = 1000;
        rec.timing.start_ns = 3000;
        rec.timing.end_ns = 3500;
        let t = encode_tick_timing(&rec, 9000);
        assert_eq!(t[6], 0b0101);
        assert_eq!(u64_at(&t, 12), 4);
        assert_eq!(u64_at(&t, 60), 9000);
        assert_eq!((f64_at(&t, 68), f64_at(&t, 76)), (2.0, 0.5));
        assert_eq!(&t[84..88], &(-1i32).to_le_bytes());
    }
}
