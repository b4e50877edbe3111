//! MCAP records appended to a byte buffer: opcode, body length, body. Bodies are written
//! with the `mcap` crate's record types (their binrw serialisation); the message record,
//! written a few thousand times a second, is laid out by hand.

use std::io::{self, Cursor};

use binrw::BinWrite;
use mcap::records::{op, MessageHeader};

/// Bytes of a message record's header fields (channel, sequence, log and publish time).
const MESSAGE_HEADER_BYTES: u64 = 2 + 4 + 8 + 8;

/// Append a record whose body is `body` (one of `mcap::records`).
pub fn put<T>(out: &mut Vec<u8>, opcode: u8, body: &T) -> io::Result<()>
where
    T: for<'a> BinWrite<Args<'a> = ()>,
{
    put_with(out, opcode, |cur| {
        body.write_le(cur).map_err(io::Error::other)
    })
}

/// Append a record whose body `write` writes.
pub fn put_with(
    out: &mut Vec<u8>,
    opcode: u8,
    write: impl FnOnce(&mut Cursor<&mut Vec<u8>>) -> io::Result<()>,
) -> io::Result<()> {
    out.push(opcode);
    let len_at = out.len();
    out.extend_from_slice(&[0; 8]);
    let body_at = out.len();
    let mut cur = Cursor::new(&mut *out);
    cur.set_position(body_at as u64);
    write(&mut cur)?;
    let body_len = (out.len() - body_at) as u64;
    out[len_at..body_at].copy_from_slice(&body_len.to_le_bytes());
    Ok(())
}

/// Append a message record.
pub fn put_message(out: &mut Vec<u8>, header: &MessageHeader, data: &[u8]) {
    out.push(op::MESSAGE);
    out.extend_from_slice(&(MESSAGE_HEADER_BYTES + data.len() as u64).to_le_bytes());
    out.extend_from_slice(&header.channel_id.to_le_bytes());
    out.extend_from_slice(&header.sequence.to_le_bytes());
    out.extend_from_slice(&header.log_time.to_le_bytes());
    out.extend_from_slice(&header.publish_time.to_le_bytes());
    out.extend_from_slice(data);
}

/// Append a schema record (its data is a length-prefixed byte array after the header).
pub fn put_schema(
    out: &mut Vec<u8>,
    header: &mcap::records::SchemaHeader,
    data: &[u8],
) -> io::Result<()> {
    put_with(out, op::SCHEMA, |cur| {
        header.write_le(cur).map_err(io::Error::other)?;
        let len = u32::try_from(data.len()).map_err(io::Error::other)?;
        len.write_le(cur).map_err(io::Error::other)?;
        std::io::Write::write_all(cur, data)
    })
}

/// Append an attachment record: header, data, and the CRC of both.
pub fn put_attachment(
    out: &mut Vec<u8>,
    header: &mcap::records::AttachmentHeader,
    data: &[u8],
) -> io::Result<()> {
    let body_at = out.len() + 9;
    put_with(out, op::ATTACHMENT, |cur| {
        header.write_le(cur).map_err(io::Error::other)?;
        (data.len() as u64)
            .write_le(cur)
            .map_err(io::Error::other)?;
        std::io::Write::write_all(cur, data)?;
        let crc = crc32fast::hash(&cur.get_ref()[body_at..]);
        crc.write_le(cur).map_err(io::Error::other)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_message_record_parses_back_with_the_mcap_crate() {
        let header = MessageHeader {
            channel_id: 3,
            sequence: 7,
            log_time: 11,
            publish_time: 13,
        };
        let mut out = Vec::new();
        put_message(&mut out, &header, b"abc");
        assert_eq!(out[0], op::MESSAGE);
        let len = u64::from_le_bytes(out[1..9].try_into().unwrap());
        assert_eq!(len as usize, out.len() - 9);
        match mcap::parse_record(out[0], &out[9..]).unwrap() {
            mcap::records::Record::Message { header: h, data } => {
                assert_eq!(h, header);
                assert_eq!(&data[..], b"abc");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_schema_record_parses_back_with_the_mcap_crate() {
        let header = mcap::records::SchemaHeader {
            id: 2,
            name: "n".into(),
            encoding: "ros2msg".into(),
        };
        let mut out = Vec::new();
        put_schema(&mut out, &header, b"float64 x").unwrap();
        match mcap::parse_record(out[0], &out[9..]).unwrap() {
            mcap::records::Record::Schema { header: h, data } => {
                assert_eq!(h, header);
                assert_eq!(&data[..], b"float64 x");
            }
            other => panic!("{other:?}"),
        }
    }
}
