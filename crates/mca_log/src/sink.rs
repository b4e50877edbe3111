//! The log file as the writer sees it: buffered, with its write position and the CRC of
//! what was written since the CRC was last taken (the data section, then the summary).

use std::fs::File;
use std::io::{self, BufWriter, Write};

/// Bytes of the file buffer (a flush hands everything to the OS anyway).
const BUFFER_BYTES: usize = 256 * 1024;

pub struct Sink {
    file: BufWriter<File>,
    pos: u64,
    crc: crc32fast::Hasher,
}

impl Sink {
    pub fn new(file: File) -> Sink {
        Sink {
            file: BufWriter::with_capacity(BUFFER_BYTES, file),
            pos: 0,
            crc: crc32fast::Hasher::new(),
        }
    }

    /// Bytes written so far: the file offset of the next byte.
    pub fn pos(&self) -> u64 {
        self.pos
    }

    /// The CRC of what was written since the last call (or the start); it restarts.
    pub fn take_crc(&mut self) -> u32 {
        std::mem::take(&mut self.crc).finalize()
    }

    /// The CRC of what was written since the last [`Sink::take_crc`], which goes on.
    pub fn crc(&self) -> u32 {
        self.crc.clone().finalize()
    }

    /// Hand everything written to the OS.
    pub fn flush_to_os(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}

impl Write for Sink {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.file.write_all(buf)?;
        self.crc.update(buf);
        self.pos += buf.len() as u64;
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}
