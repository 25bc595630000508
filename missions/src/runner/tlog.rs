//! Telemetry logs (`.tlog`): every MAVLink frame of a link, each record an 8-byte big-endian
//! UNIX timestamp [µs] followed by the raw frame bytes. This is the format QGroundControl and
//! MAVProxy write and pymavlink (`mavutil.mavlink_connection("x.tlog")`), MAVExplorer and
//! `mavlogdump.py` read.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

use super::frame::leading_frame_len;

/// Wall-clock time [µs since the UNIX epoch] (0 if the clock is before 1970).
pub fn unix_time_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
}

/// Appends records to a telemetry log, buffered; [`TlogWriter::flush`] makes them durable.
pub struct TlogWriter<W: Write> {
    inner: BufWriter<W>,
    records: u64,
}

impl TlogWriter<File> {
    /// Create (truncate) a log file.
    pub fn create(path: impl AsRef<Path>) -> io::Result<Self> {
        Ok(Self::new(File::create(path)?))
    }
}

impl<W: Write> TlogWriter<W> {
    /// Wrap any writer.
    pub fn new(writer: W) -> Self {
        Self {
            inner: BufWriter::with_capacity(64 * 1024, writer),
            records: 0,
        }
    }

    /// Append one frame received or sent at `unix_us`.
    pub fn write(&mut self, unix_us: u64, frame: &[u8]) -> io::Result<()> {
        self.inner.write_all(&unix_us.to_be_bytes())?;
        self.inner.write_all(frame)?;
        self.records += 1;
        Ok(())
    }

    /// Push buffered records to the writer.
    pub fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }

    /// Records written so far.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Flush and return the writer.
    pub fn into_inner(self) -> io::Result<W> {
        self.inner.into_inner().map_err(|e| e.into_error())
    }
}

/// One record read back.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlogRecord {
    /// Timestamp [µs since the UNIX epoch].
    pub unix_us: u64,
    /// The raw frame.
    pub frame: Vec<u8>,
}

/// A parsed log: its records and whether it ends in a partial record (a run killed mid-write).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Tlog {
    /// Complete records in order.
    pub records: Vec<TlogRecord>,
    /// Bytes at the end that do not form a complete record.
    pub trailing_bytes: usize,
}

/// Why a log could not be parsed.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum TlogError {
    /// The byte after a timestamp is not a MAVLink start byte.
    #[error("tlog: no MAVLink frame after the timestamp at byte {offset}")]
    NotAFrame {
        /// Offset of the record.
        offset: usize,
    },
}

/// Parse a whole log. A record cut short at the very end is counted in
/// [`Tlog::trailing_bytes`], not an error: a killed run's log reads up to the kill.
pub fn parse_tlog(bytes: &[u8]) -> Result<Tlog, TlogError> {
    let mut log = Tlog::default();
    let mut i = 0;
    while i < bytes.len() {
        let rest = &bytes[i..];
        let Some((stamp, body)) = rest.split_first_chunk::<8>() else {
            log.trailing_bytes = rest.len();
            break;
        };
        match body.first() {
            None => {
                log.trailing_bytes = rest.len();
                break;
            }
            Some(0xFD | 0xFE) => {}
            Some(_) => return Err(TlogError::NotAFrame { offset: i }),
        }
        let Some(n) = leading_frame_len(body) else {
            log.trailing_bytes = rest.len();
            break;
        };
        log.records.push(TlogRecord {
            unix_us: u64::from_be_bytes(*stamp),
            frame: body[..n].to_vec(),
        });
        i += 8 + n;
    }
    Ok(log)
}
