//! MAVLink framing on the ground-station side: encode our messages as MAVLink 2 frames, split
//! received datagrams into frames (v1 and v2, signed or not), check their CRC and decode them.
//!
//! The raw frame bytes are kept because the telemetry log (`.tlog`) stores every frame exactly
//! as it crossed the link, including frames the dialect cannot decode. Serialisation follows
//! <https://mavlink.io/en/guide/serialization.html>: CRC-16/MCRF4XX over the frame after the
//! start byte plus the message's CRC_EXTRA.

use mavlink_ext::airball::MavMessage;
use mavlink_ext::{MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message, calculate_crc};

/// System id the runner uses on the link (the usual ground-station id, as QGroundControl).
pub const GCS_SYSTEM_ID: u8 = 255;
/// Component id the runner uses (MAV_COMP_ID_MISSIONPLANNER, as QGroundControl).
pub const GCS_COMPONENT_ID: u8 = 190;

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
/// MAVLink 2 incompatibility flag: a 13-byte signature follows the checksum.
const IFLAG_SIGNED: u8 = 0x01;
const SIGNATURE_LEN: usize = 13;
const V1_HEADER_LEN: usize = 6;
const V2_HEADER_LEN: usize = 10;
const CHECKSUM_LEN: usize = 2;

/// Encodes messages as MAVLink 2 frames with a running sequence number.
#[derive(Debug, Clone)]
pub struct Encoder {
    system_id: u8,
    component_id: u8,
    sequence: u8,
}

impl Encoder {
    /// An encoder sending as `system_id` / `component_id`.
    pub fn new(system_id: u8, component_id: u8) -> Self {
        Self {
            system_id,
            component_id,
            sequence: 0,
        }
    }

    /// The frame bytes of `msg` (payload trailing zeros trimmed, as MAVLink 2 requires).
    pub fn encode(&mut self, msg: &MavMessage) -> Vec<u8> {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message(
            MavHeader {
                system_id: u32::from(self.system_id),
                component_id: self.component_id,
                sequence: self.sequence,
            },
            msg,
        );
        self.sequence = self.sequence.wrapping_add(1);
        raw.raw_bytes().to_vec()
    }
}

/// One frame found in a datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    /// The whole frame as received (start byte to checksum or signature).
    pub bytes: &'a [u8],
    /// Wire version.
    pub version: MavlinkVersion,
    /// Sender system id.
    pub system_id: u8,
    /// Sender component id.
    pub component_id: u8,
    /// Message id.
    pub msg_id: u32,
    /// Payload as on the wire (MAVLink 2: trailing zeros trimmed).
    pub payload: &'a [u8],
    /// Whether the dialect knows the message (only then can the CRC be checked and the frame
    /// decoded).
    pub known: bool,
}

impl Frame<'_> {
    /// Decode with the dialect; `None` for unknown messages and for payloads the dialect rejects
    /// (e.g. an enum value it lacks).
    pub fn decode(&self) -> Option<MavMessage> {
        if !self.known {
            return None;
        }
        MavMessage::parse(self.version, self.msg_id, self.payload).ok()
    }
}

/// CRC_EXTRA of a message id the dialect knows, `None` otherwise (0 is a legal CRC_EXTRA, so
/// an id is known when it also has a default message).
fn crc_extra(msg_id: u32) -> Option<u8> {
    MavMessage::default_message_from_id(msg_id).map(|_| MavMessage::extra_crc(msg_id))
}

/// Length of the frame starting at `b[0]` (a start byte), `None` when cut short.
fn frame_len(b: &[u8]) -> Option<usize> {
    let stx = *b.first()?;
    let payload_len = usize::from(*b.get(1)?);
    let len = if stx == STX_V2 {
        let flags = *b.get(2)?;
        if flags & !IFLAG_SIGNED != 0 {
            // Unknown incompatibility flags: the spec says drop the frame.
            return None;
        }
        let signed = flags & IFLAG_SIGNED != 0;
        V2_HEADER_LEN + payload_len + CHECKSUM_LEN + if signed { SIGNATURE_LEN } else { 0 }
    } else {
        V1_HEADER_LEN + payload_len + CHECKSUM_LEN
    };
    (len <= b.len()).then_some(len)
}

/// Parse the complete frame `b` (exactly [`frame_len`] bytes). `None` when the dialect knows the
/// message and the checksum is wrong.
fn parse_frame(b: &[u8]) -> Option<Frame<'_>> {
    let v2 = b[0] == STX_V2;
    let payload_len = usize::from(b[1]);
    let (header_len, version, system_id, component_id, msg_id) = if v2 {
        let id = u32::from(b[7]) | u32::from(b[8]) << 8 | u32::from(b[9]) << 16;
        (V2_HEADER_LEN, MavlinkVersion::V2, b[5], b[6], id)
    } else {
        (
            V1_HEADER_LEN,
            MavlinkVersion::V1,
            b[3],
            b[4],
            u32::from(b[5]),
        )
    };
    let crc_at = header_len + payload_len;
    let payload = &b[header_len..crc_at];
    let extra = crc_extra(msg_id);
    if let Some(extra) = extra {
        let got = u16::from_le_bytes([b[crc_at], b[crc_at + 1]]);
        if calculate_crc(&b[1..crc_at], extra) != got {
            return None;
        }
    }
    Some(Frame {
        bytes: b,
        version,
        system_id,
        component_id,
        msg_id,
        payload,
        known: extra.is_some(),
    })
}

/// Split a datagram into frames. Bytes that are not a frame (garbage, a frame cut short, a
/// known message with a bad checksum) are skipped one byte at a time, so a corrupt frame cannot
/// hide a good one behind it.
pub fn split_frames(buf: &[u8]) -> Vec<Frame<'_>> {
    let mut frames = Vec::new();
    let mut i = 0;
    while i < buf.len() {
        let rest = &buf[i..];
        if rest[0] != STX_V1 && rest[0] != STX_V2 {
            i += 1;
            continue;
        }
        let found = frame_len(rest)
            .and_then(|n| parse_frame(&rest[..n]).map(|f| (f, n)))
            // A frame of an unknown message has no checkable CRC: believe it only where the
            // next frame (or the end of the datagram) follows it.
            .filter(|(f, n)| f.known || rest.get(*n).is_none_or(|&b| b == STX_V1 || b == STX_V2));
        match found {
            Some((frame, n)) => {
                frames.push(frame);
                i += n;
            }
            None => i += 1,
        }
    }
    frames
}

/// Length of the frame at the start of `b`, if `b` starts with a complete frame (used to walk a
/// telemetry log, whose records carry no length of their own).
pub fn leading_frame_len(b: &[u8]) -> Option<usize> {
    match b.first() {
        Some(&STX_V1) | Some(&STX_V2) => frame_len(b),
        _ => None,
    }
}
