//! Service messages every client expects an answer to: PING (MAVSDK pings PX4 every 5 s) and
//! MAVLink FTP, which is not implemented and therefore NAKed at once (clients.md §4).

use mavlink_ext::airball::{FILE_TRANSFER_PROTOCOL_DATA, MavMessage};

use super::core::GcsCore;
use super::outbox::{Dest, LinkId};
use super::wire::RxFrame;

impl GcsCore {
    /// PING (deprecated in the spec, but MAVSDK pings PX4 every 5 s, §8.3): answer requests
    /// (target 0/0) to the sender.
    #[allow(deprecated)]
    pub(super) fn handle_ping(&mut self, link: LinkId, f: &RxFrame) {
        match f.decode() {
            Ok(MavMessage::PING(p)) if p.target_system == 0 && p.target_component == 0 => {
                let reply = mavlink_ext::airball::PING_DATA {
                    time_usec: p.time_usec,
                    seq: p.seq,
                    target_system: f.sys_id,
                    target_component: f.comp_id,
                };
                self.out.send(Dest::Link(link), &MavMessage::PING(reply));
            }
            // A reply to someone's ping: nothing to do.
            Ok(_) => self.ignored(link),
            Err(_) => self.bad_enum(link),
        }
    }

    /// MAVLink FTP is not implemented: NAK every request at once, so MAVProxy falls back to
    /// PARAM_REQUEST_LIST after ~1 s instead of retrying for ~11 s (clients.md §4(c)).
    pub(super) fn handle_ftp(
        &mut self,
        link: LinkId,
        src: (u8, u8),
        m: &FILE_TRANSFER_PROTOCOL_DATA,
    ) {
        if !(m.target_system == 0 || m.target_system == self.cfg.system_id) {
            return self.not_for_us(link);
        }
        const ACK: u8 = 128;
        const NAK: u8 = 129;
        const ERR_FAIL: u8 = 1;
        const ERR_FILE_NOT_FOUND: u8 = 10;
        let req = m.payload;
        let opcode = req[3];
        let mut p = [0u8; 251];
        let seq = u16::from_le_bytes([req[0], req[1]]).wrapping_add(1);
        p[0..2].copy_from_slice(&seq.to_le_bytes());
        p[2] = req[2];
        p[5] = opcode;
        match opcode {
            // TerminateSession, ResetSessions: nothing open, so success.
            1 | 2 => p[3] = ACK,
            // ListDirectory, OpenFileRO, OpenFileWO, CalcFileCRC32: no file system here.
            3 | 4 | 11 | 14 => {
                p[3] = NAK;
                p[4] = 1;
                p[12] = ERR_FILE_NOT_FOUND;
            }
            _ => {
                p[3] = NAK;
                p[4] = 1;
                p[12] = ERR_FAIL;
            }
        }
        let reply = FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system: src.0,
            target_component: src.1,
            payload: p,
        };
        self.out
            .send(Dest::Link(link), &MavMessage::FILE_TRANSFER_PROTOCOL(reply));
    }
}
