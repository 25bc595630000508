//! MAVLink framing: parse v1/v2 frames out of datagrams, check their CRC, and encode v2 frames.
//!
//! The framing is done here rather than through `mavlink_core`'s readers because the vehicle must
//! see frames the dialect cannot decode (an unknown command id in COMMAND_LONG still needs a
//! COMMAND_ACK UNSUPPORTED, mavlink_compat.md §4.1 and clients.md §6.6) and must count what it
//! drops. Serialization follows <https://mavlink.io/en/guide/serialization.html>: CRC-16/MCRF4XX
//! over everything after the start byte plus the message's CRC_EXTRA; MAVLink 2 payloads have
//! their trailing zeros trimmed on the wire and are zero-extended on receive. Signed MAVLink 2
//! frames (13-byte trailer, mavlink.io "Message Signing") are parsed with their trailer and the
//! bytes the signature covers ([`parse_frames`]); checking them is [`super::signing`]'s job.

use mavlink_ext::airball::MavMessage;
use mavlink_ext::{MavlinkVersion, Message, calculate_crc};

use super::signing::{self, SecretKey, TRAILER_LEN, Trailer};

/// Maximum MAVLink payload length [bytes].
pub const MAX_PAYLOAD: usize = 255;
/// MAVLink 1 start byte.
const STX_V1: u8 = 0xFE;
/// MAVLink 2 start byte.
const STX_V2: u8 = 0xFD;
/// MAVLink 2 incompatibility flag: the frame is signed (13-byte trailer).
const IFLAG_SIGNED: u8 = 0x01;

/// One received frame that passed the CRC check, payload zero-extended to 255 bytes.
#[derive(Clone)]
pub struct RxFrame {
    /// Wire protocol version of the frame.
    pub version: MavlinkVersion,
    /// Sender's packet sequence number.
    pub seq: u8,
    /// Sender system id.
    pub sys_id: u8,
    /// Sender component id.
    pub comp_id: u8,
    /// Message id.
    pub msg_id: u32,
    /// Payload length on the wire [bytes] (before zero extension).
    pub len: usize,
    /// Payload, zero-extended: bytes past `len` are 0, as MAVLink 2 trimming requires.
    pub payload: [u8; MAX_PAYLOAD],
}

impl std::fmt::Debug for RxFrame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RxFrame")
            .field("version", &self.version)
            .field("sys_id", &self.sys_id)
            .field("comp_id", &self.comp_id)
            .field("msg_id", &self.msg_id)
            .field("len", &self.len)
            .finish()
    }
}

impl RxFrame {
    /// Build a frame from a dialect message, as a client would send it (tests, loopback).
    pub fn from_message(sys_id: u8, comp_id: u8, msg: &MavMessage) -> Self {
        let mut payload = [0u8; MAX_PAYLOAD];
        let len = msg.ser(MavlinkVersion::V2, &mut payload);
        Self {
            version: MavlinkVersion::V2,
            seq: 0,
            sys_id,
            comp_id,
            msg_id: msg.message_id(),
            len,
            payload,
        }
    }

    /// Build a frame from a raw payload (for messages the dialect cannot express, e.g. unknown
    /// enum values).
    pub fn from_raw(sys_id: u8, comp_id: u8, msg_id: u32, bytes: &[u8]) -> Self {
        let mut payload = [0u8; MAX_PAYLOAD];
        let len = bytes.len().min(MAX_PAYLOAD);
        payload[..len].copy_from_slice(&bytes[..len]);
        Self {
            version: MavlinkVersion::V2,
            seq: 0,
            sys_id,
            comp_id,
            msg_id,
            len,
            payload,
        }
    }

    /// The payload bytes as they arrived (not zero-extended).
    pub fn wire_payload(&self) -> &[u8] {
        &self.payload[..self.len]
    }

    /// Decode with the dialect. Fails on unknown ids and on enum values the dialect lacks.
    pub fn decode(&self) -> Result<MavMessage, mavlink_ext::error::ParserError> {
        MavMessage::parse(self.version, self.msg_id, self.wire_payload())
    }
}

/// Why bytes of a datagram were not delivered as a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// A complete frame whose checksum did not match.
    BadCrc,
    /// Bytes that are not a frame: no start byte, a frame cut short, or unknown
    /// incompatibility flags.
    Malformed,
    /// A well-formed frame with a message id the dialect does not know (its CRC cannot be
    /// checked without CRC_EXTRA).
    UnknownMessage(u32),
    /// A signed MAVLink 2 frame that cannot be verified: from [`parse_datagram`] always, and in
    /// the vehicle while no signing key is set (mavlink_compat.md §13: a receiver that cannot
    /// check signatures drops signed frames).
    Signed,
}

/// A frame with what signing needs: its trailer and the bytes the signature covers.
#[derive(Debug, Clone)]
pub struct ParsedFrame<'a> {
    /// The frame.
    pub frame: RxFrame,
    /// The signature trailer of a signed MAVLink 2 frame.
    pub trailer: Option<Trailer>,
    /// Start byte through CRC as received (what the signature covers).
    pub signed_bytes: &'a [u8],
}

/// Whether the dialect knows `msg_id` (a CRC_EXTRA of 0 is legal, so 0 alone is not proof).
fn known_message(msg_id: u32) -> Option<u8> {
    let extra = MavMessage::extra_crc(msg_id);
    if extra != 0 || MavMessage::default_message_from_id(msg_id).is_some() {
        Some(extra)
    } else {
        None
    }
}

/// Split a datagram into frames. `sink` receives every frame or error in order. Garbage between
/// frames is reported once per run as [`FrameError::Malformed`]; after a bad CRC the scan resumes
/// one byte later, so a corrupt frame cannot hide a good one behind it. A signed frame is
/// [`FrameError::Signed`] here: whoever cannot check its signature must not trust it (the
/// vehicle checks them through [`parse_frames`]).
pub fn parse_datagram(buf: &[u8], mut sink: impl FnMut(Result<RxFrame, FrameError>)) {
    parse_frames(buf, |r| {
        sink(match r {
            Ok(p) if p.trailer.is_some() => Err(FrameError::Signed),
            Ok(p) => Ok(p.frame),
            Err(e) => Err(e),
        })
    });
}

/// [`parse_datagram`] with each frame's signature trailer and signed bytes.
pub fn parse_frames<'a>(buf: &'a [u8], mut sink: impl FnMut(Result<ParsedFrame<'a>, FrameError>)) {
    let mut i = 0;
    let mut in_garbage = false;
    while i < buf.len() {
        let stx = buf[i];
        if stx != STX_V1 && stx != STX_V2 {
            if !in_garbage {
                sink(Err(FrameError::Malformed));
                in_garbage = true;
            }
            i += 1;
            continue;
        }
        in_garbage = false;
        match parse_one(&buf[i..]) {
            Ok((frame, used)) => {
                sink(Ok(frame));
                i += used;
            }
            Err((FrameError::BadCrc, _)) => {
                sink(Err(FrameError::BadCrc));
                i += 1;
                // Do not report the bytes that follow as garbage: they belong to the bad frame.
                in_garbage = true;
            }
            Err((e, used)) => {
                sink(Err(e));
                i += used.max(1);
            }
        }
    }
}

/// Parse one frame at the start of `b`. On error returns how many bytes to skip.
fn parse_one(b: &[u8]) -> Result<(ParsedFrame<'_>, usize), (FrameError, usize)> {
    let v2 = b[0] == STX_V2;
    let header = if v2 { 10 } else { 6 };
    if b.len() < header + 2 {
        return Err((FrameError::Malformed, b.len()));
    }
    let len = usize::from(b[1]);
    let (incompat, seq, sys_id, comp_id, msg_id) = if v2 {
        let id = u32::from(b[7]) | (u32::from(b[8]) << 8) | (u32::from(b[9]) << 16);
        (b[2], b[4], b[5], b[6], id)
    } else {
        (0, b[2], b[3], b[4], u32::from(b[5]))
    };
    let signed = incompat & IFLAG_SIGNED != 0;
    let total = header + len + 2 + if signed { TRAILER_LEN } else { 0 };
    if b.len() < total {
        return Err((FrameError::Malformed, b.len()));
    }
    if incompat & !IFLAG_SIGNED != 0 {
        // Unknown incompatibility flags: the spec requires dropping the frame.
        return Err((FrameError::Malformed, total));
    }
    let Some(extra) = known_message(msg_id) else {
        return Err((FrameError::UnknownMessage(msg_id), total));
    };
    let crc_rx = u16::from(b[header + len]) | (u16::from(b[header + len + 1]) << 8);
    if calculate_crc(&b[1..header + len], extra) != crc_rx {
        return Err((FrameError::BadCrc, 1));
    }
    let crc_end = header + len + 2;
    let trailer = b
        .get(crc_end..crc_end + TRAILER_LEN)
        .filter(|_| signed)
        .and_then(|t| <&[u8; TRAILER_LEN]>::try_from(t).ok())
        .map(Trailer::parse);
    let mut payload = [0u8; MAX_PAYLOAD];
    payload[..len].copy_from_slice(&b[header..header + len]);
    let version = if v2 {
        MavlinkVersion::V2
    } else {
        MavlinkVersion::V1
    };
    Ok((
        ParsedFrame {
            frame: RxFrame {
                version,
                seq,
                sys_id,
                comp_id,
                msg_id,
                len,
                payload,
            },
            trailer,
            signed_bytes: &b[..crc_end],
        },
        total,
    ))
}

/// A message payload ready to be framed (MAVLink 2, trailing zeros already trimmed).
#[derive(Clone, PartialEq, Eq)]
pub struct Payload {
    /// Message id.
    pub msg_id: u32,
    /// Number of valid bytes in `bytes`.
    pub len: usize,
    /// Payload bytes.
    pub bytes: [u8; MAX_PAYLOAD],
}

impl std::fmt::Debug for Payload {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Payload(id {}, {} bytes)", self.msg_id, self.len)
    }
}

impl Payload {
    /// Serialize a dialect message.
    pub fn from_message(msg: &MavMessage) -> Self {
        let mut bytes = [0u8; MAX_PAYLOAD];
        let len = msg.ser(MavlinkVersion::V2, &mut bytes);
        Self {
            msg_id: msg.message_id(),
            len,
            bytes,
        }
    }

    /// A hand-encoded payload (trailing zeros are trimmed here, keeping at least one byte).
    pub fn from_raw(msg_id: u32, raw: &[u8]) -> Self {
        let mut bytes = [0u8; MAX_PAYLOAD];
        let n = raw.len().min(MAX_PAYLOAD);
        bytes[..n].copy_from_slice(&raw[..n]);
        let mut len = n;
        while len > 1 && bytes[len - 1] == 0 {
            len -= 1;
        }
        Self { msg_id, len, bytes }
    }

    /// Decode with the dialect (tests and diagnostics).
    pub fn decode(&self) -> Result<MavMessage, mavlink_ext::error::ParserError> {
        MavMessage::parse(MavlinkVersion::V2, self.msg_id, &self.bytes[..self.len])
    }
}

/// Encode a MAVLink 2 frame into `out` (cleared first). Returns the frame length.
pub fn encode_v2(out: &mut Vec<u8>, seq: u8, sys_id: u8, comp_id: u8, p: &Payload) -> usize {
    encode_v2_flags(out, seq, sys_id, comp_id, p, 0)
}

/// Encode a signed MAVLink 2 frame: the signed flag is set before the CRC is computed (the CRC
/// covers it), then the trailer for `link_id` and `timestamp` [10 µs ticks since 2015] follows.
#[allow(clippy::too_many_arguments)]
pub fn encode_v2_signed(
    out: &mut Vec<u8>,
    seq: u8,
    sys_id: u8,
    comp_id: u8,
    p: &Payload,
    key: &SecretKey,
    link_id: u8,
    timestamp: u64,
) -> usize {
    encode_v2_flags(out, seq, sys_id, comp_id, p, IFLAG_SIGNED);
    let t = Trailer {
        link_id,
        timestamp,
        signature: signing::signature(key, out, link_id, timestamp),
    };
    out.extend_from_slice(&t.encode());
    out.len()
}

fn encode_v2_flags(
    out: &mut Vec<u8>,
    seq: u8,
    sys_id: u8,
    comp_id: u8,
    p: &Payload,
    incompat: u8,
) -> usize {
    out.clear();
    let id = p.msg_id;
    out.extend_from_slice(&[
        STX_V2,
        p.len as u8,
        incompat,
        0,
        seq,
        sys_id,
        comp_id,
        (id & 0xFF) as u8,
        ((id >> 8) & 0xFF) as u8,
        ((id >> 16) & 0xFF) as u8,
    ]);
    out.extend_from_slice(&p.bytes[..p.len]);
    let crc = calculate_crc(&out[1..], MavMessage::extra_crc(id));
    out.extend_from_slice(&crc.to_le_bytes());
    out.len()
}

/// Little-endian reader over a zero-extended payload (hand decoding of messages whose enum
/// fields may hold values the dialect lacks).
pub struct Reader<'a>(pub &'a [u8; MAX_PAYLOAD]);

impl Reader<'_> {
    /// u8 at `off`.
    pub fn u8(&self, off: usize) -> u8 {
        self.0[off]
    }
    /// u16 at `off`.
    pub fn u16(&self, off: usize) -> u16 {
        u16::from_le_bytes([self.0[off], self.0[off + 1]])
    }
    /// i16 at `off`.
    pub fn i16(&self, off: usize) -> i16 {
        i16::from_le_bytes([self.0[off], self.0[off + 1]])
    }
    /// u32 at `off`.
    pub fn u32(&self, off: usize) -> u32 {
        u32::from_le_bytes([
            self.0[off],
            self.0[off + 1],
            self.0[off + 2],
            self.0[off + 3],
        ])
    }
    /// i32 at `off`.
    pub fn i32(&self, off: usize) -> i32 {
        self.u32(off) as i32
    }
    /// f32 at `off`.
    pub fn f32(&self, off: usize) -> f32 {
        f32::from_bits(self.u32(off))
    }
}

/// Little-endian writer building a hand-encoded payload.
#[derive(Default)]
pub struct Writer(pub Vec<u8>);

impl Writer {
    /// Append a u8.
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.0.push(v);
        self
    }
    /// Append a u16.
    pub fn u16(&mut self, v: u16) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    /// Append an i32.
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    /// Append a u32.
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    /// Append an f32.
    pub fn f32(&mut self, v: f32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink_ext::airball::{HEARTBEAT_DATA, MavAutopilot, MavModeFlag, MavState, MavType};

    fn heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0x0004_0000,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    #[test]
    fn v2_round_trip_through_own_encoder_and_parser() {
        let mut buf = Vec::new();
        encode_v2(&mut buf, 7, 255, 190, &Payload::from_message(&heartbeat()));
        let mut got = Vec::new();
        parse_datagram(&buf, |r| got.push(r));
        assert_eq!(got.len(), 1);
        let f = got.pop().unwrap().unwrap();
        assert_eq!((f.seq, f.sys_id, f.comp_id, f.msg_id), (7, 255, 190, 0));
        assert_eq!(f.decode().unwrap(), heartbeat());
    }

    #[test]
    fn v1_frames_are_accepted() {
        let mut raw = mavlink_ext::MAVLinkV1MessageRaw::new();
        raw.serialize_message(
            mavlink_ext::MavHeader {
                system_id: 255,
                component_id: 0,
                sequence: 3,
            },
            &heartbeat(),
        );
        let mut got = Vec::new();
        parse_datagram(raw.raw_bytes(), |r| got.push(r));
        let f = got.pop().unwrap().unwrap();
        assert_eq!(f.version, MavlinkVersion::V1);
        assert_eq!(f.decode().unwrap(), heartbeat());
    }

    #[test]
    fn bad_crc_and_garbage_are_reported_and_the_next_frame_survives() {
        let mut good = Vec::new();
        encode_v2(&mut good, 1, 1, 1, &Payload::from_message(&heartbeat()));
        let mut bad = good.clone();
        bad[12] ^= 0x55;
        let mut dgram = vec![0x00, 0x11];
        dgram.extend_from_slice(&bad);
        dgram.extend_from_slice(&good);
        let mut ok = 0;
        let mut crc = 0;
        let mut junk = 0;
        parse_datagram(&dgram, |r| match r {
            Ok(_) => ok += 1,
            Err(FrameError::BadCrc) => crc += 1,
            Err(FrameError::Malformed) => junk += 1,
            Err(e) => panic!("{e:?}"),
        });
        assert_eq!((ok, crc, junk), (1, 1, 1));
    }

    #[test]
    fn unknown_message_id_and_truncation_are_classified() {
        let p = Payload::from_raw(4242, &[1, 2, 3]);
        let mut buf = Vec::new();
        encode_v2(&mut buf, 0, 1, 1, &p);
        let mut got = Vec::new();
        parse_datagram(&buf, |r| got.push(r.err()));
        assert_eq!(got, vec![Some(FrameError::UnknownMessage(4242))]);
        let mut hb = Vec::new();
        encode_v2(&mut hb, 0, 1, 1, &Payload::from_message(&heartbeat()));
        let mut got = Vec::new();
        parse_datagram(&hb[..hb.len() - 3], |r| got.push(r.err()));
        assert_eq!(got, vec![Some(FrameError::Malformed)]);
    }

    fn hex(s: &str) -> Vec<u8> {
        (0..s.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
            .collect()
    }

    /// A GCS heartbeat signed by pymavlink 2.4.50 (`sign_packet`) with key 0, 1, …, 31, link id
    /// 3 and timestamp 0x12_3456_789A: the interop reference for both directions.
    const PYMAVLINK_SIGNED_HB: &str =
        "fd09010000ffbe000000000000000608000403dab0039a78563412004816aa6eb113";

    fn reference_key() -> SecretKey {
        SecretKey::new(std::array::from_fn(|i| i as u8)).unwrap()
    }

    #[test]
    fn signed_frames_match_pymavlink_byte_for_byte() {
        let p = Payload::from_raw(0, &[0, 0, 0, 0, 6, 8, 0, 4, 3]);
        let mut buf = Vec::new();
        encode_v2_signed(
            &mut buf,
            0,
            255,
            190,
            &p,
            &reference_key(),
            3,
            0x12_3456_789A,
        );
        assert_eq!(buf, hex(PYMAVLINK_SIGNED_HB));
    }

    #[test]
    fn signed_frames_parse_with_their_trailer_and_verify() {
        let bytes = hex(PYMAVLINK_SIGNED_HB);
        let mut got = Vec::new();
        parse_frames(&bytes, |r| {
            let p = r.unwrap();
            got.push((p.frame.msg_id, p.trailer, p.signed_bytes.to_vec()));
        });
        let (id, trailer, covered) = got.pop().unwrap();
        let t = trailer.unwrap();
        assert_eq!((id, t.link_id, t.timestamp), (0, 3, 0x12_3456_789A));
        assert_eq!(covered, bytes[..bytes.len() - 13]);
        let mut s = signing::Signing::with_key(Some(reference_key()), 0);
        assert_eq!(s.verify(255, 190, &covered, &t), signing::Verdict::Valid);
        // The plain parser cannot check it, so it does not deliver it.
        let mut got = Vec::new();
        parse_datagram(&bytes, |r| got.push(r.err()));
        assert_eq!(got, vec![Some(FrameError::Signed)]);
        // An unsigned frame has no trailer.
        let mut plain = Vec::new();
        encode_v2(&mut plain, 0, 1, 1, &Payload::from_message(&heartbeat()));
        parse_frames(&plain, |r| assert!(r.unwrap().trailer.is_none()));
    }

    #[test]
    fn raw_payload_trims_trailing_zeros() {
        let p = Payload::from_raw(77, &[5, 0, 3, 0, 0, 0]);
        assert_eq!(p.len, 3);
        assert_eq!(Payload::from_raw(77, &[0, 0]).len, 1);
    }
}
