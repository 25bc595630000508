//! Telemetry logs (`.tlog`): every MAVLink frame of a link, each record an 8-byte big-endian
//! UNIX timestamp [µs] followed by the raw frame bytes. This is the format QGroundControl and
//! MAVProxy write and pymavlink (`mavutil.mavlink_connection("x.tlog")`), MAVExplorer and
//! `mavlogdump.py` read.
//!
//! Durability against a killed run: records are buffered (one `write(2)` per 64 KiB instead of
//! per frame), and the writer flushes itself at the first write [`FLUSH_INTERVAL`] or more after
//! its last flush, whoever the caller is. A record therefore reaches the operating system at
//! most one interval (plus the gap to the next record: telemetry arrives every few ms) after it
//! was written, and a SIGKILL of the runner loses at most that much of the log. Flushing moves
//! bytes into the page cache (it survives the process, not a power cut: no fsync).

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Longest time buffered records wait for a flush while records keep coming [wall] (200 ms: at
/// most a fifth of a second of log lost to a kill, at five `write(2)` calls a second).
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(200);

use super::frame::leading_frame_len;

/// Wall-clock time [µs since the UNIX epoch] (0 if the clock is before 1970).
pub fn unix_time_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
}

/// Appends records to a telemetry log, buffered; flushed by [`TlogWriter::flush`] and by
/// itself every [`FLUSH_INTERVAL`] (module docs).
pub struct TlogWriter<W: Write> {
    inner: BufWriter<W>,
    records: u64,
    flush_interval: Duration,
    last_flush: Instant,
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
            flush_interval: FLUSH_INTERVAL,
            last_flush: Instant::now(),
        }
    }

    /// The same writer flushing itself every `interval` instead of [`FLUSH_INTERVAL`]
    /// (`Duration::ZERO`: after every record).
    pub fn with_flush_interval(mut self, interval: Duration) -> Self {
        self.flush_interval = interval;
        self
    }

    /// Append one frame received or sent at `unix_us`; flushes when the interval is due.
    pub fn write(&mut self, unix_us: u64, frame: &[u8]) -> io::Result<()> {
        self.inner.write_all(&unix_us.to_be_bytes())?;
        self.inner.write_all(frame)?;
        self.records += 1;
        if self.last_flush.elapsed() >= self.flush_interval {
            self.flush()?;
        }
        Ok(())
    }

    /// Push buffered records to the writer.
    pub fn flush(&mut self) -> io::Result<()> {
        self.last_flush = Instant::now();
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::RefCell;
    use std::rc::Rc;

    /// A writer whose bytes the test can see while the TlogWriter still owns it.
    #[derive(Clone, Default)]
    struct Shared(Rc<RefCell<Vec<u8>>>);

    impl Write for Shared {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            self.0.borrow_mut().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    const FRAME: [u8; 12] = [0xFD, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0x12, 0x34];

    #[test]
    fn records_reach_the_file_once_the_interval_is_due() {
        let out = Shared::default();
        let t0 = std::time::Instant::now();
        let mut w = TlogWriter::new(out.clone()).with_flush_interval(Duration::from_millis(30));
        w.write(1, &FRAME).expect("write");
        // Only judged when the write really came inside the interval (a preempted test thread
        // may reach it late, and then a flush is right).
        if t0.elapsed() < Duration::from_millis(30) {
            assert!(out.0.borrow().is_empty(), "flushed before the interval");
        }
        std::thread::sleep(Duration::from_millis(40));
        w.write(2, &FRAME).expect("write");
        // Both records, whole: the flush comes after a complete record.
        assert_eq!(out.0.borrow().len(), 2 * (8 + FRAME.len()));
        let log = parse_tlog(&out.0.borrow()).expect("parse");
        assert_eq!(log.records.len(), 2);
        assert_eq!(log.trailing_bytes, 0);
    }

    #[test]
    fn zero_interval_flushes_every_record_and_default_is_the_documented_bound() {
        let out = Shared::default();
        let mut w = TlogWriter::new(out.clone()).with_flush_interval(Duration::ZERO);
        for t in 0..3 {
            w.write(t, &FRAME).expect("write");
            assert_eq!(
                out.0.borrow().len() as u64,
                (t + 1) * (8 + FRAME.len() as u64)
            );
        }
        assert_eq!(TlogWriter::new(Vec::new()).flush_interval, FLUSH_INTERVAL);
    }
}
