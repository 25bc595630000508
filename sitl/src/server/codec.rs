//! MAVLink framing for the simulator link.
//!
//! [`FrameParser`] is an incremental MAVLink 1 / MAVLink 2 frame parser over a fixed buffer. It
//! never fails: junk bytes, frames with a bad checksum, unknown message ids, payloads that do not
//! decode and truncated frames are counted in [`LinkStats`] and skipped. We parse frames ourselves
//! (instead of `mavlink_core::MavlinkReader`) because the socket is read with timeouts and in
//! non-blocking mode, and because a truncated frame must not stall a lockstep link (see
//! [`FrameParser::resync_stalled`]). [`FrameWriter`] appends MAVLink 2 frames to a reused byte
//! buffer so that a whole exchange goes out in one `write`.
//!
//! Frame layout: <https://mavlink.io/en/guide/serialization.html>.

use std::io::{self, Read};

use mavlink_ext::airball::MavMessage;
use mavlink_ext::error::ParserError;
use mavlink_ext::{MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message, calculate_crc};

/// MAVLink 1 start-of-frame marker.
pub const STX_V1: u8 = 0xFE;
/// MAVLink 2 start-of-frame marker.
pub const STX_V2: u8 = 0xFD;
/// STX, len, seq, sysid, compid, msgid.
const V1_HEADER_LEN: usize = 6;
/// STX, len, incompat, compat, seq, sysid, compid, msgid (3 bytes).
const V2_HEADER_LEN: usize = 10;
const CHECKSUM_LEN: usize = 2;
const SIGNATURE_LEN: usize = 13;
const IFLAG_SIGNED: u8 = 0x01;
/// Read buffer size: many maximum-size frames, so one `read` drains a burst.
const BUFFER_LEN: usize = 16 * 1024;

/// Counters of what arrived on a link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Frames with a valid checksum that decoded into a message.
    pub frames_ok: u64,
    /// Candidate frames whose checksum did not match (or with unsupported incompat flags).
    pub crc_errors: u64,
    /// Frames of a message id the dialect does not know.
    pub unknown_ids: u64,
    /// Frames with a valid checksum whose payload did not decode (e.g. unknown enum value).
    pub undecodable: u64,
    /// Incomplete frames abandoned because a complete frame followed inside them.
    pub truncated: u64,
    /// Bytes outside any frame.
    pub junk_bytes: u64,
}

impl LinkStats {
    /// Frames counted and skipped (everything but `frames_ok` and loose junk bytes).
    pub fn bad_frames(&self) -> u64 {
        self.crc_errors + self.unknown_ids + self.undecodable + self.truncated
    }

    /// Add another link's counters to these.
    pub fn accumulate(&mut self, other: &LinkStats) {
        self.frames_ok += other.frames_ok;
        self.crc_errors += other.crc_errors;
        self.unknown_ids += other.unknown_ids;
        self.undecodable += other.undecodable;
        self.truncated += other.truncated;
        self.junk_bytes += other.junk_bytes;
    }
}

/// One decoded frame.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Sender and sequence number.
    pub header: MavHeader,
    /// The message.
    pub msg: MavMessage,
    /// Protocol version the frame used.
    pub version: MavlinkVersion,
}

/// What the bytes at one STX position are.
enum Candidate {
    /// Not enough bytes yet.
    Incomplete,
    /// Checksum valid; `len` bytes long.
    Valid { len: usize },
    /// Structurally a frame of `len` bytes, but the id is not in the dialect.
    Unknown { len: usize },
    /// Checksum mismatch or unsupported flags.
    Bad,
}

/// Incremental MAVLink 1/2 parser over a fixed buffer (no allocation after construction).
pub struct FrameParser {
    buf: Box<[u8]>,
    start: usize,
    end: usize,
    stats: LinkStats,
}

impl Default for FrameParser {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameParser {
    /// An empty parser.
    pub fn new() -> Self {
        Self {
            buf: vec![0; BUFFER_LEN].into_boxed_slice(),
            start: 0,
            end: 0,
            stats: LinkStats::default(),
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    /// Bytes buffered but not yet consumed.
    pub fn buffered(&self) -> usize {
        self.end - self.start
    }

    /// Discard buffered bytes (a new connection starts clean). Counters are kept.
    pub fn clear(&mut self) {
        self.start = 0;
        self.end = 0;
    }

    /// Append bytes (tests and non-socket sources).
    pub fn push(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(BUFFER_LEN / 2) {
            self.make_room();
            let n = chunk.len().min(self.buf.len() - self.end);
            self.buf[self.end..self.end + n].copy_from_slice(&chunk[..n]);
            self.end += n;
        }
    }

    /// One `read` from `src` into the buffer; returns what `read` returned (0 = end of stream).
    pub fn fill_from<R: Read>(&mut self, src: &mut R) -> io::Result<usize> {
        self.make_room();
        let n = src.read(&mut self.buf[self.end..])?;
        self.end += n;
        Ok(n)
    }

    /// Compact so that at least half the buffer is free at the end.
    fn make_room(&mut self) {
        if self.start == self.end {
            self.start = 0;
            self.end = 0;
        } else if self.end > self.buf.len() / 2 {
            if self.start == 0 && self.end == self.buf.len() {
                // A full buffer always holds a complete candidate (frames are ≤ 280 bytes), so
                // this cannot happen through `next_frame`; drop the oldest byte defensively.
                self.start = 1;
                self.stats.junk_bytes += 1;
            }
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
        }
    }

    /// The next decodable frame, or `None` when more bytes are needed.
    pub fn next_frame(&mut self) -> Option<Frame> {
        loop {
            let data = &self.buf[self.start..self.end];
            let Some(pos) = data.iter().position(|&b| b == STX_V1 || b == STX_V2) else {
                self.stats.junk_bytes += data.len() as u64;
                self.start = 0;
                self.end = 0;
                return None;
            };
            self.stats.junk_bytes += pos as u64;
            self.start += pos;
            match self.candidate_at(self.start) {
                Candidate::Incomplete => return None,
                Candidate::Bad => {
                    // A false STX or a corrupted frame: resync on the next byte.
                    self.stats.crc_errors += 1;
                    self.start += 1;
                }
                Candidate::Unknown { len } => {
                    self.stats.unknown_ids += 1;
                    // Skip the whole frame only if it plausibly is one (the next frame or the
                    // end of the data follows); otherwise it may be garbage hiding a real frame.
                    let next = self.start + len;
                    let plausible = next == self.end || matches!(self.buf[next], STX_V1 | STX_V2);
                    self.start += if plausible { len } else { 1 };
                }
                Candidate::Valid { len } => {
                    let at = self.start;
                    self.start += len;
                    match decode(&self.buf[at..at + len]) {
                        Ok(frame) => {
                            self.stats.frames_ok += 1;
                            return Some(frame);
                        }
                        Err(ParserError::UnknownMessage { .. }) => self.stats.unknown_ids += 1,
                        Err(_) => self.stats.undecodable += 1,
                    }
                }
            }
        }
    }

    /// Call when no more bytes are available and [`Self::next_frame`] returned `None` with bytes
    /// still buffered. If a complete valid frame starts inside the pending partial frame, the
    /// partial one cannot be real (its tail never came, e.g. garbage with a large length byte):
    /// drop it so the valid frame is not held back until more bytes arrive, which on a lockstep
    /// link would be never. Returns whether anything was dropped.
    pub fn resync_stalled(&mut self) -> bool {
        if self.buffered() == 0 {
            return false;
        }
        for j in self.start + 1..self.end {
            if matches!(self.buf[j], STX_V1 | STX_V2)
                && matches!(self.candidate_at(j), Candidate::Valid { .. })
            {
                self.stats.truncated += 1;
                self.stats.junk_bytes += (j - self.start - 1) as u64;
                self.start = j;
                return true;
            }
        }
        false
    }

    /// Classify the bytes at `i` (which holds an STX).
    fn candidate_at(&self, i: usize) -> Candidate {
        let avail = self.end - i;
        let b = &self.buf[i..self.end];
        let (header_len, trailer_len, msgid) = if b[0] == STX_V1 {
            if avail < V1_HEADER_LEN {
                return Candidate::Incomplete;
            }
            (V1_HEADER_LEN, CHECKSUM_LEN, u32::from(b[5]))
        } else {
            if avail < V2_HEADER_LEN {
                return Candidate::Incomplete;
            }
            let incompat = b[2];
            if incompat & !IFLAG_SIGNED != 0 {
                return Candidate::Bad;
            }
            let signature = if incompat & IFLAG_SIGNED != 0 {
                SIGNATURE_LEN
            } else {
                0
            };
            let msgid = u32::from(b[7]) | u32::from(b[8]) << 8 | u32::from(b[9]) << 16;
            (V2_HEADER_LEN, CHECKSUM_LEN + signature, msgid)
        };
        let payload_len = usize::from(b[1]);
        let len = header_len + payload_len + trailer_len;
        if avail < len {
            return Candidate::Incomplete;
        }
        let crc_at = header_len + payload_len;
        let crc_rx = u16::from_le_bytes([b[crc_at], b[crc_at + 1]]);
        if calculate_crc(&b[1..crc_at], MavMessage::extra_crc(msgid)) == crc_rx {
            Candidate::Valid { len }
        } else if MavMessage::default_message_from_id(msgid).is_none() {
            Candidate::Unknown { len }
        } else {
            Candidate::Bad
        }
    }
}

/// Decode one complete frame whose checksum is valid. Signatures are not verified (the
/// simulator link is a local point-to-point TCP connection).
fn decode(b: &[u8]) -> Result<Frame, ParserError> {
    let payload_len = usize::from(b[1]);
    let (version, header, msgid, payload_at) = if b[0] == STX_V1 {
        let header = MavHeader {
            sequence: b[2],
            system_id: u32::from(b[3]),
            component_id: b[4],
        };
        (MavlinkVersion::V1, header, u32::from(b[5]), V1_HEADER_LEN)
    } else {
        let header = MavHeader {
            sequence: b[4],
            system_id: u32::from(b[5]),
            component_id: b[6],
        };
        let msgid = u32::from(b[7]) | u32::from(b[8]) << 8 | u32::from(b[9]) << 16;
        (MavlinkVersion::V2, header, msgid, V2_HEADER_LEN)
    };
    // A MAVLink 2 payload may be shorter than the message (trailing zeros trimmed); the
    // generated `parse` zero-extends it.
    let msg = MavMessage::parse(version, msgid, &b[payload_at..payload_at + payload_len])?;
    Ok(Frame {
        header,
        msg,
        version,
    })
}

/// Appends MAVLink 2 frames from one sender to a reused byte buffer.
pub struct FrameWriter {
    raw: MAVLinkV2MessageRaw,
    system_id: u8,
    component_id: u8,
    sequence: u8,
    /// Encoded bytes not yet written to the socket.
    pub out: Vec<u8>,
}

impl FrameWriter {
    /// A writer for sender `system_id`/`component_id`.
    pub fn new(system_id: u8, component_id: u8) -> Self {
        Self {
            raw: MAVLinkV2MessageRaw::new(),
            system_id,
            component_id,
            sequence: 0,
            out: Vec::with_capacity(4096),
        }
    }

    /// Encode `msg` and append it to [`Self::out`].
    pub fn push(&mut self, msg: &MavMessage) {
        let header = MavHeader {
            system_id: u32::from(self.system_id),
            component_id: self.component_id,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.raw.serialize_message(header, msg);
        self.out.extend_from_slice(self.raw.raw_bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink_ext::airball::{HEARTBEAT_DATA, HIL_ACTUATOR_CONTROLS_DATA};

    fn actuator(t: u64) -> MavMessage {
        MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
            time_usec: t,
            controls: [0.25; 16],
            ..Default::default()
        })
    }

    fn encoded(msgs: &[MavMessage]) -> Vec<u8> {
        let mut w = FrameWriter::new(1, 1);
        for m in msgs {
            w.push(m);
        }
        w.out
    }

    fn times(p: &mut FrameParser) -> Vec<u64> {
        let mut v = Vec::new();
        while let Some(f) = p.next_frame() {
            if let MavMessage::HIL_ACTUATOR_CONTROLS(a) = f.msg {
                v.push(a.time_usec);
            }
        }
        v
    }

    #[test]
    fn round_trip_v2_and_split_delivery() {
        let bytes = encoded(&[actuator(1), actuator(2), actuator(3)]);
        let mut p = FrameParser::new();
        for chunk in bytes.chunks(7) {
            p.push(chunk);
        }
        assert_eq!(times(&mut p), vec![1, 2, 3]);
        assert_eq!(p.stats().frames_ok, 3);
        assert_eq!(p.stats().bad_frames(), 0);
        assert_eq!(p.stats().junk_bytes, 0);
    }

    #[test]
    fn accepts_mavlink1() {
        let mut buf = Vec::new();
        let header = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 9,
        };
        mavlink_ext::write_v1_msg(&mut buf, header, &actuator(77)).unwrap();
        assert_eq!(buf[0], STX_V1);
        let mut p = FrameParser::new();
        p.push(&buf);
        let f = p.next_frame().unwrap();
        assert_eq!(f.version, MavlinkVersion::V1);
        assert_eq!(f.header.sequence, 9);
        assert!(matches!(f.msg, MavMessage::HIL_ACTUATOR_CONTROLS(a) if a.time_usec == 77));
    }

    #[test]
    fn junk_bad_crc_and_unknown_ids_are_counted_and_skipped() {
        let mut p = FrameParser::new();
        p.push(&[1, 2, 3, 4, 5]);
        let mut bad = encoded(&[actuator(5)]);
        let n = bad.len();
        bad[n - 1] ^= 0xFF; // break the checksum
        p.push(&bad);
        // A structurally valid MAVLink 2 frame with an id no dialect defines.
        let mut unknown = vec![STX_V2, 2, 0, 0, 0, 1, 1, 0xEF, 0xBE, 0xAD, 9, 9];
        let crc = calculate_crc(&unknown[1..], 0);
        unknown.extend_from_slice(&crc.to_le_bytes());
        p.push(&unknown);
        p.push(&encoded(&[actuator(6)]));
        assert_eq!(times(&mut p), vec![6]);
        let s = p.stats();
        assert_eq!(s.crc_errors, 1);
        assert_eq!(s.unknown_ids, 1);
        assert!(s.junk_bytes >= 5);
        assert_eq!(s.frames_ok, 1);
    }

    #[test]
    fn truncated_frame_does_not_hold_back_the_next_one() {
        let mut p = FrameParser::new();
        // An STX with a length byte of 255: the parser waits for 267 more bytes that never come.
        p.push(&[STX_V2, 255, 0, 0, 0]);
        p.push(&encoded(&[actuator(8)]));
        assert!(p.next_frame().is_none());
        assert!(p.resync_stalled());
        assert_eq!(times(&mut p), vec![8]);
        assert_eq!(p.stats().truncated, 1);
        assert!(!p.resync_stalled());
    }

    #[test]
    fn a_partial_real_frame_is_kept() {
        let bytes = encoded(&[actuator(9)]);
        let mut p = FrameParser::new();
        p.push(&bytes[..20]);
        assert!(p.next_frame().is_none());
        assert!(!p.resync_stalled());
        p.push(&bytes[20..]);
        assert_eq!(times(&mut p), vec![9]);
    }

    #[test]
    fn undecodable_payload_is_counted() {
        // HEARTBEAT with an out-of-range MAV_TYPE value (enum parse fails) but a valid checksum.
        let good = encoded(&[MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavlink_version: 3,
            ..Default::default()
        })]);
        let mut frame = good.clone();
        frame[V2_HEADER_LEN + 4] = 250; // mavtype byte
        let crc_at = frame.len() - 2;
        let crc = calculate_crc(&frame[1..crc_at], MavMessage::extra_crc(0));
        frame[crc_at..].copy_from_slice(&crc.to_le_bytes());
        let mut p = FrameParser::new();
        p.push(&frame);
        assert!(p.next_frame().is_none());
        assert_eq!(p.stats().undecodable, 1);
    }

    #[test]
    fn writer_numbers_frames() {
        let bytes = encoded(&[actuator(1), actuator(2)]);
        let mut p = FrameParser::new();
        p.push(&bytes);
        assert_eq!(p.next_frame().unwrap().header.sequence, 0);
        let f = p.next_frame().unwrap();
        assert_eq!(
            (f.header.sequence, f.header.system_id, f.header.component_id),
            (1, 1, 1)
        );
    }
}
