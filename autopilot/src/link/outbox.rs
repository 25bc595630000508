//! Messages the protocol logic wants sent, with their destination. The protocol state machines
//! only fill an [`Outbox`]; the socket layer frames and sends it (tests read it directly).

use mavlink_ext::airball::{MavMessage, MavSeverity, STATUSTEXT_DATA};

use super::vehicle::Severity;
use super::wire::Payload;

/// Index of a link in [`super::GcsServer`] (0 = GCS link, 1 = API link when both exist).
pub type LinkId = usize;

/// Where a message goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dest {
    /// Every peer of one link (replies go back on the link the request came from).
    Link(LinkId),
    /// Every peer of every link (HEARTBEAT on change, PARAM_VALUE on change, STATUSTEXT).
    All,
}

impl Dest {
    /// Does a message for `self` go out on `link`?
    pub fn includes(self, link: LinkId) -> bool {
        match self {
            Self::Link(l) => l == link,
            Self::All => true,
        }
    }
}

/// One message to send.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outgoing {
    /// Destination.
    pub dest: Dest,
    /// Encoded payload.
    pub payload: Payload,
}

/// A queue of outgoing messages.
#[derive(Debug, Default)]
pub struct Outbox {
    items: Vec<Outgoing>,
    /// STATUSTEXT `id` for multi-chunk texts (0 = single chunk).
    text_id: u16,
}

impl Outbox {
    /// Queue a dialect message.
    pub fn send(&mut self, dest: Dest, msg: &MavMessage) {
        self.items.push(Outgoing {
            dest,
            payload: Payload::from_message(msg),
        });
    }

    /// Queue a hand-encoded payload (for messages carrying enum values the dialect lacks).
    pub fn send_raw(&mut self, dest: Dest, msg_id: u32, bytes: &[u8]) {
        self.items.push(Outgoing {
            dest,
            payload: Payload::from_raw(msg_id, bytes),
        });
    }

    /// Queue a STATUSTEXT, split into 50-byte chunks with a shared id when longer.
    pub fn status_text(&mut self, dest: Dest, severity: Severity, text: &str) {
        let bytes = text.as_bytes();
        let chunks: Vec<&[u8]> = if bytes.is_empty() {
            vec![&[][..]]
        } else {
            bytes.chunks(50).collect()
        };
        let id = if chunks.len() > 1 {
            self.text_id = self.text_id.wrapping_add(1).max(1);
            self.text_id
        } else {
            0
        };
        for (seq, chunk) in chunks.iter().enumerate() {
            let mut data = [0u8; 50];
            data[..chunk.len()].copy_from_slice(chunk);
            let msg = MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity: mav_severity(severity),
                text: data.into(),
                id,
                chunk_seq: seq as u8,
            });
            self.send(dest, &msg);
        }
    }

    /// Take everything queued.
    pub fn drain(&mut self) -> std::vec::Drain<'_, Outgoing> {
        self.items.drain(..)
    }

    /// Queued messages (tests).
    pub fn items(&self) -> &[Outgoing] {
        &self.items
    }

    /// Number queued.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Nothing queued.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }
}

/// Severity → MAV_SEVERITY.
pub fn mav_severity(s: Severity) -> MavSeverity {
    match s {
        Severity::Emergency => MavSeverity::MAV_SEVERITY_EMERGENCY,
        Severity::Alert => MavSeverity::MAV_SEVERITY_ALERT,
        Severity::Critical => MavSeverity::MAV_SEVERITY_CRITICAL,
        Severity::Error => MavSeverity::MAV_SEVERITY_ERROR,
        Severity::Warning => MavSeverity::MAV_SEVERITY_WARNING,
        Severity::Notice => MavSeverity::MAV_SEVERITY_NOTICE,
        Severity::Info => MavSeverity::MAV_SEVERITY_INFO,
        Severity::Debug => MavSeverity::MAV_SEVERITY_DEBUG,
    }
}
