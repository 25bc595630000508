//! Frame repair for fuzzing and test traffic: recompute the CRCs of mutated frames so that
//! mutated payloads get past the CRC check and reach the message handlers. Shared by the
//! autopilot's and the simulator's fuzz harnesses.

use crate::airball::MavMessage;
use crate::{Message, calculate_crc};

/// Recompute, in place, the CRC of every complete MAVLink 1/2 frame found by walking `buf` from
/// its start (frame after frame; a byte that does not start a complete frame is stepped over).
/// Ids the dialect does not know get CRC_EXTRA 0, as a sender that knew them would not use.
pub fn seal_crcs(buf: &mut [u8]) {
    let mut i = 0;
    while i < buf.len() {
        let b = &buf[i..];
        let (header, trailer, msg_id) = match b {
            [0xFE, _, _, _, _, id, ..] => (6, 2, u32::from(*id)),
            [0xFD, _, flags, _, _, _, _, a, b2, c, ..] => {
                let sig = if flags & 1 != 0 { 13 } else { 0 };
                (
                    10,
                    2 + sig,
                    u32::from(*a) | u32::from(*b2) << 8 | u32::from(*c) << 16,
                )
            }
            _ => {
                i += 1;
                continue;
            }
        };
        let len = usize::from(b[1]);
        let total = header + len + trailer;
        if b.len() < total {
            i += 1;
            continue;
        }
        let crc = calculate_crc(&b[1..header + len], MavMessage::extra_crc(msg_id));
        buf[i + header + len..i + header + len + 2].copy_from_slice(&crc.to_le_bytes());
        i += total;
    }
}
