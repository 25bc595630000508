//! MAVLink 2 message signing: the signature, the local timestamp and the replay-protection
//! stream table (mavlink.io "Message Signing"; mavlink_compat.md §13). The interop reference is
//! pymavlink (`MAVLink.check_signature`, `MAVLink_message.sign_packet`) and the C library's
//! `mavlink_signature_check`, whose rules this follows:
//!
//! - signature = first 6 bytes of SHA-256(key ‖ header ‖ payload ‖ CRC ‖ link_id ‖ timestamp),
//!   the header starting at the 0xFD start byte and carrying the signed incompatibility flag;
//! - the timestamp counts 10 µs ticks since 2015-01-01 00:00:00 UTC (48 bits on the wire);
//! - streams are keyed by (link_id, system id, component id); a stream's timestamps must
//!   strictly increase (a replay repeats or lowers one), and a stream not seen before is accepted
//!   only if its timestamp is at most one minute behind the local timestamp;
//! - the local timestamp never goes back: it is the maximum of the stored value, the wall clock
//!   and every validly signed timestamp received, and it grows by one per frame sent.
//!
//! Differences from pymavlink, on purpose: the signature is checked *before* the stream table is
//! touched (pymavlink records a forged frame's timestamp first, so a forged frame with a huge
//! timestamp blocks the real stream), and the wall clock advances the local timestamp on every
//! poll, not only at start (as ArduPilot does from GPS time): a vehicle sending ~100 frames/s
//! would otherwise fall minutes behind a ground station that starts its stream at the wall clock,
//! and that station would reject the vehicle's frames as a stale new stream.
//!
//! One key and one stream table serve all links (as the C library's global streams); each
//! link signs with its own link id. The key is never logged: [`SecretKey`]'s `Debug` redacts it.

use sha2::{Digest, Sha256};

/// Secret key length [bytes].
pub const KEY_LEN: usize = 32;
/// Signature trailer length: link id, 48-bit timestamp, 48-bit signature [bytes].
pub const TRAILER_LEN: usize = 13;
/// Unix time of the signing epoch, 2015-01-01 00:00:00 UTC [s].
pub const EPOCH_UNIX_S: u64 = 1_420_070_400;
/// How far a new stream may lag the local timestamp [10 µs ticks] (one minute).
pub const NEW_STREAM_WINDOW: u64 = 6_000_000;
/// Most streams remembered (the C library keeps 16). Beyond it a new stream needs a slot whose
/// stream has gone stale (see [`Signing::verify`]).
pub const MAX_STREAMS: usize = 32;
/// The wire carries 48 bits of timestamp.
const TIMESTAMP_MASK: u64 = (1 << 48) - 1;

/// Signing timestamp [10 µs ticks since 2015-01-01] for a Unix time [µs]; 0 before the epoch.
pub fn timestamp_from_unix_us(unix_us: u64) -> u64 {
    unix_us.saturating_sub(EPOCH_UNIX_S * 1_000_000) / 10
}

/// A 32-byte secret key. Never all zero: an all-zero key means "signing off" (SETUP_SIGNING,
/// ArduPilot and PX4), and a key everybody knows would authenticate nothing.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct SecretKey([u8; KEY_LEN]);

impl SecretKey {
    /// The key, or `None` for the all-zero "no key".
    pub fn new(bytes: [u8; KEY_LEN]) -> Option<Self> {
        bytes.iter().any(|&b| b != 0).then_some(Self(bytes))
    }

    /// The key bytes (for persistence; do not print them).
    pub fn bytes(&self) -> &[u8; KEY_LEN] {
        &self.0
    }
}

impl std::fmt::Debug for SecretKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SecretKey(<redacted>)")
    }
}

/// The 13-byte trailer of a signed frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Trailer {
    /// The sender's link id.
    pub link_id: u8,
    /// The sender's timestamp [10 µs ticks since 2015-01-01].
    pub timestamp: u64,
    /// The 48-bit signature.
    pub signature: [u8; 6],
}

impl Trailer {
    /// Read a trailer (link id, timestamp little-endian, signature).
    pub fn parse(b: &[u8; TRAILER_LEN]) -> Self {
        let mut ts = [0u8; 8];
        ts[..6].copy_from_slice(&b[1..7]);
        let mut signature = [0u8; 6];
        signature.copy_from_slice(&b[7..13]);
        Self {
            link_id: b[0],
            timestamp: u64::from_le_bytes(ts),
            signature,
        }
    }

    /// The wire bytes.
    pub fn encode(&self) -> [u8; TRAILER_LEN] {
        let mut b = [0u8; TRAILER_LEN];
        b[0] = self.link_id;
        b[1..7].copy_from_slice(&(self.timestamp & TIMESTAMP_MASK).to_le_bytes()[..6]);
        b[7..13].copy_from_slice(&self.signature);
        b
    }
}

/// The signature of `frame` (start byte through CRC, signed flag set) sent on `link_id` at
/// `timestamp`.
pub fn signature(key: &SecretKey, frame: &[u8], link_id: u8, timestamp: u64) -> [u8; 6] {
    let mut h = Sha256::new();
    h.update(key.0);
    h.update(frame);
    h.update([link_id]);
    h.update(&(timestamp & TIMESTAMP_MASK).to_le_bytes()[..6]);
    let d = h.finalize();
    let mut s = [0u8; 6];
    s.copy_from_slice(&d[..6]);
    s
}

/// The outcome of checking a signed frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Signature right, timestamp fresh: the stream and the local timestamp were advanced.
    Valid,
    /// The signature does not match (wrong key, tampered frame, or no key to check with).
    BadSignature,
    /// The stream has already seen this or a later timestamp (a replayed or reordered frame).
    Replay,
    /// A new stream whose timestamp is more than a minute behind the local one.
    StaleNewStream,
    /// A new stream, but every slot holds a stream that is still fresh.
    NoStreamSlot,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Stream {
    link_id: u8,
    sys_id: u8,
    comp_id: u8,
    last_timestamp: u64,
}

/// How a SETUP_SIGNING changed the key.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeyChange {
    /// A key is now set (new, or the same one again).
    Set,
    /// Signing is now off (all-zero key).
    Disabled,
}

/// Signing state of the vehicle: key, local timestamp and stream table.
#[derive(Debug, Clone, Default)]
pub struct Signing {
    key: Option<SecretKey>,
    timestamp: u64,
    streams: Vec<Stream>,
}

impl Signing {
    /// Signing off, timestamp 0.
    pub fn disabled() -> Self {
        Self::default()
    }

    /// State loaded from storage: `key` (None = off) and the stored timestamp [10 µs ticks].
    pub fn with_key(key: Option<SecretKey>, timestamp: u64) -> Self {
        Self {
            key,
            timestamp,
            streams: Vec::new(),
        }
    }

    /// A key is set: outgoing frames are signed and the policy applies to incoming ones.
    pub fn is_active(&self) -> bool {
        self.key.is_some()
    }

    /// The key, if any (persistence only).
    pub fn key(&self) -> Option<&SecretKey> {
        self.key.as_ref()
    }

    /// The local timestamp [10 µs ticks since 2015-01-01]: the next frame sent carries it.
    pub fn timestamp(&self) -> u64 {
        self.timestamp
    }

    /// Streams remembered.
    pub fn stream_count(&self) -> usize {
        self.streams.len()
    }

    /// The wall clock says it is `unix_us` [µs since 1970]: the local timestamp is at least
    /// that (never lowered, so a clock stepped back cannot reopen old timestamps).
    pub fn observe_clock(&mut self, unix_us: u64) {
        self.timestamp = self.timestamp.max(timestamp_from_unix_us(unix_us));
    }

    /// Check a signed frame from (`sys_id`, `comp_id`): `frame` is start byte through CRC.
    /// Only a valid frame changes state (stream timestamp, local timestamp), so a forged frame
    /// cannot poison a stream. Without a key nothing can be checked: [`Verdict::BadSignature`].
    pub fn verify(&mut self, sys_id: u8, comp_id: u8, frame: &[u8], t: &Trailer) -> Verdict {
        let Some(key) = &self.key else {
            return Verdict::BadSignature;
        };
        // Not constant-time: the 48-bit tag is compared once per frame and a timing oracle over
        // UDP at microsecond resolution does not get close to 2^48 tries.
        if signature(key, frame, t.link_id, t.timestamp) != t.signature {
            return Verdict::BadSignature;
        }
        let at = self
            .streams
            .iter()
            .position(|s| (s.link_id, s.sys_id, s.comp_id) == (t.link_id, sys_id, comp_id));
        match at {
            Some(i) => {
                if t.timestamp <= self.streams[i].last_timestamp {
                    return Verdict::Replay;
                }
                self.streams[i].last_timestamp = t.timestamp;
            }
            None => {
                if t.timestamp.saturating_add(NEW_STREAM_WINDOW) < self.timestamp {
                    return Verdict::StaleNewStream;
                }
                let stream = Stream {
                    link_id: t.link_id,
                    sys_id,
                    comp_id,
                    last_timestamp: t.timestamp,
                };
                if self.streams.len() < MAX_STREAMS {
                    self.streams.push(stream);
                } else {
                    // Reuse the slot of a stream that has gone quiet for more than the new-stream
                    // window: any replay of its frames carries a timestamp at most its last one,
                    // which a new stream would refuse as stale anyway, so forgetting it is safe.
                    let oldest = self
                        .streams
                        .iter()
                        .enumerate()
                        .min_by_key(|(_, s)| s.last_timestamp)
                        .map(|(i, s)| (i, s.last_timestamp));
                    match oldest {
                        Some((i, last))
                            if last.saturating_add(NEW_STREAM_WINDOW) < self.timestamp =>
                        {
                            self.streams[i] = stream;
                        }
                        _ => return Verdict::NoStreamSlot,
                    }
                }
            }
        }
        self.timestamp = self.timestamp.max(t.timestamp);
        Verdict::Valid
    }

    /// Key and timestamp for the next outgoing frame (None when signing is off); the local
    /// timestamp then grows by one, so no two frames share one.
    pub fn next_tx(&mut self) -> Option<(SecretKey, u64)> {
        let key = self.key?;
        let ts = self.timestamp;
        self.timestamp = self.timestamp.saturating_add(1);
        Some((key, ts))
    }

    /// SETUP_SIGNING: `key` (all zero = off) with `initial_timestamp` [10 µs ticks]. The local
    /// timestamp only moves forward (a lower initial timestamp would reopen the new-stream
    /// window to frames recorded earlier with the same key). A different key forgets the
    /// streams: frames of the old key no longer verify anyway.
    pub fn set_key(&mut self, key: [u8; KEY_LEN], initial_timestamp: u64) -> KeyChange {
        let key = SecretKey::new(key);
        if key != self.key {
            self.streams.clear();
        }
        self.key = key;
        self.timestamp = self.timestamp.max(initial_timestamp);
        match self.key {
            Some(_) => KeyChange::Set,
            None => KeyChange::Disabled,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const KEY: [u8; 32] = [7; 32];
    /// 2026-01-01 [µs since 1970], a fake wall clock.
    const WALL_US: u64 = 1_767_225_600_000_000;

    fn signed(s: &Signing, link_id: u8, ts: u64, body: &[u8]) -> Trailer {
        let key = s.key().copied().unwrap();
        Trailer {
            link_id,
            timestamp: ts,
            signature: signature(&key, body, link_id, ts),
        }
    }

    fn active() -> Signing {
        let mut s = Signing::with_key(SecretKey::new(KEY), 0);
        s.observe_clock(WALL_US);
        s
    }

    #[test]
    fn timestamp_counts_ten_microsecond_ticks_from_2015() {
        assert_eq!(timestamp_from_unix_us(EPOCH_UNIX_S * 1_000_000), 0);
        assert_eq!(
            timestamp_from_unix_us(EPOCH_UNIX_S * 1_000_000 + 1_000),
            100
        );
        assert_eq!(timestamp_from_unix_us(0), 0, "before the epoch");
    }

    #[test]
    fn signature_matches_an_independent_sha256_of_the_concatenation() {
        let key = SecretKey::new(KEY).unwrap();
        let frame = [0xFD, 1, 1, 0, 5, 255, 190, 0, 0, 0, 42, 0x12, 0x34];
        let sig = signature(&key, &frame, 3, 0x0102_0304_0506);
        let mut all = KEY.to_vec();
        all.extend_from_slice(&frame);
        all.extend_from_slice(&[3, 6, 5, 4, 3, 2, 1]);
        assert_eq!(sig[..], Sha256::digest(&all)[..6]);
    }

    #[test]
    fn trailer_round_trips_and_truncates_to_48_bits() {
        let t = Trailer {
            link_id: 9,
            timestamp: 0x0000_A1B2_C3D4_E5F6,
            signature: [1, 2, 3, 4, 5, 6],
        };
        assert_eq!(Trailer::parse(&t.encode()), t);
        let big = Trailer {
            timestamp: u64::MAX,
            ..t
        };
        assert_eq!(Trailer::parse(&big.encode()).timestamp, TIMESTAMP_MASK);
    }

    #[test]
    fn valid_frames_advance_the_stream_and_replays_are_refused() {
        let mut s = active();
        let now = s.timestamp();
        let body = b"frame";
        let t1 = signed(&s, 0, now + 10, body);
        assert_eq!(s.verify(255, 190, body, &t1), Verdict::Valid);
        assert_eq!(
            s.verify(255, 190, body, &t1),
            Verdict::Replay,
            "same bytes again"
        );
        let older = signed(&s, 0, now + 5, body);
        assert_eq!(s.verify(255, 190, body, &older), Verdict::Replay);
        let t2 = signed(&s, 0, now + 11, body);
        assert_eq!(s.verify(255, 190, body, &t2), Verdict::Valid);
        // The same timestamp on another link id or from another component is another stream.
        let other_link = signed(&s, 1, now + 11, body);
        assert_eq!(s.verify(255, 190, body, &other_link), Verdict::Valid);
        assert_eq!(s.verify(255, 191, body, &t2), Verdict::Valid);
        assert_eq!(s.stream_count(), 3);
    }

    #[test]
    fn bad_signatures_are_refused_and_change_nothing() {
        let mut s = active();
        let now = s.timestamp();
        let body = b"frame";
        let mut t = signed(&s, 0, now + 1_000_000_000, body);
        t.signature[0] ^= 1;
        assert_eq!(s.verify(255, 190, body, &t), Verdict::BadSignature);
        assert_eq!(
            s.timestamp(),
            now,
            "a forged timestamp does not move the clock"
        );
        assert_eq!(s.stream_count(), 0, "nor open a stream");
        // The real stream still works afterwards.
        let good = signed(&s, 0, now + 1, body);
        assert_eq!(s.verify(255, 190, body, &good), Verdict::Valid);
        // Tampering with the covered bytes breaks the signature too.
        let t3 = signed(&s, 0, now + 2, body);
        assert_eq!(s.verify(255, 190, b"frxme", &t3), Verdict::BadSignature);
        let no_key = &mut Signing::disabled();
        assert_eq!(no_key.verify(255, 190, body, &good), Verdict::BadSignature);
    }

    #[test]
    fn new_streams_are_accepted_only_within_a_minute_of_the_local_timestamp() {
        let mut s = active();
        let now = s.timestamp();
        let body = b"x";
        let late = signed(&s, 0, now - NEW_STREAM_WINDOW - 1, body);
        assert_eq!(s.verify(255, 190, body, &late), Verdict::StaleNewStream);
        let edge = signed(&s, 0, now - NEW_STREAM_WINDOW, body);
        assert_eq!(s.verify(255, 190, body, &edge), Verdict::Valid);
        // An existing stream may lag as far as it likes as long as it increases.
        let next = signed(&s, 0, now - NEW_STREAM_WINDOW + 1, body);
        assert_eq!(s.verify(255, 190, body, &next), Verdict::Valid);
    }

    #[test]
    fn local_timestamp_is_the_max_of_stored_wall_and_received_and_counts_frames() {
        let mut s = Signing::with_key(SecretKey::new(KEY), 123);
        assert_eq!(s.timestamp(), 123, "stored");
        s.observe_clock(WALL_US);
        let wall = timestamp_from_unix_us(WALL_US);
        assert_eq!(s.timestamp(), wall, "wall clock ahead of the stored value");
        s.observe_clock(WALL_US - 60_000_000);
        assert_eq!(s.timestamp(), wall, "a clock stepped back is ignored");
        let body = b"x";
        let ahead = signed(&s, 0, wall + 500, body);
        assert_eq!(s.verify(255, 190, body, &ahead), Verdict::Valid);
        assert_eq!(s.timestamp(), wall + 500, "a valid frame from the future");
        assert_eq!(s.next_tx().map(|(_, t)| t), Some(wall + 500));
        assert_eq!(s.next_tx().map(|(_, t)| t), Some(wall + 501));
        assert_eq!(s.timestamp(), wall + 502);
        assert!(Signing::disabled().next_tx().is_none());
    }

    #[test]
    fn a_full_table_reuses_only_slots_of_stale_streams() {
        let mut s = active();
        let now = s.timestamp();
        let body = b"x";
        for sys in 0..MAX_STREAMS as u8 {
            let t = signed(&s, 0, now, body);
            assert_eq!(s.verify(sys, 1, body, &t), Verdict::Valid);
        }
        let t = signed(&s, 0, now, body);
        assert_eq!(s.verify(200, 1, body, &t), Verdict::NoStreamSlot);
        // A minute and a bit later the old streams are stale: their slots may be reused.
        s.observe_clock(WALL_US + 61_000_000);
        let later = s.timestamp();
        let t = signed(&s, 0, later, body);
        assert_eq!(s.verify(200, 1, body, &t), Verdict::Valid);
        assert_eq!(s.stream_count(), MAX_STREAMS);
        // The evicted stream's old frames are still refused, now as stale.
        let old = signed(&s, 0, now, body);
        assert_ne!(s.verify(0, 1, body, &old), Verdict::Valid);
    }

    #[test]
    fn setup_sets_or_clears_the_key_and_never_lowers_the_timestamp() {
        let mut s = Signing::disabled();
        assert!(!s.is_active());
        assert_eq!(s.set_key(KEY, 1_000), KeyChange::Set);
        assert!(s.is_active());
        assert_eq!(s.timestamp(), 1_000);
        assert_eq!(s.set_key(KEY, 10), KeyChange::Set);
        assert_eq!(
            s.timestamp(),
            1_000,
            "a lower initial timestamp does not rewind"
        );
        assert_eq!(s.set_key([0; 32], 0), KeyChange::Disabled);
        assert!(!s.is_active());
        assert!(SecretKey::new([0; 32]).is_none());
        assert_eq!(
            format!("{:?}", SecretKey::new(KEY).unwrap()),
            "SecretKey(<redacted>)"
        );
        assert!(
            !format!("{:?}", active()).contains("7, 7"),
            "the key never prints"
        );
    }
}
