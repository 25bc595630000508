//! One UDP link with PX4's SITL behaviour plus a peer table (mavlink_compat.md §1.1).
//!
//! The socket binds its local port and sends to a default remote from the start, unsolicited,
//! because every client listens passively (QGC on 14550, MAVSDK `udpin://:14540`, pymavlink
//! `udpin:`). Every address that sends a valid frame becomes a peer and gets all traffic too, so
//! QGC and a script on the same link do not steal each other's stream (PX4 latches to a single
//! peer). Peers silent for the timeout are dropped; the default remote is always kept.
//! Non-blocking std sockets: the vehicle loop drains them each poll, so nothing runs when the
//! loop is wedged (no heartbeat from a dead autopilot, mavlink.io heartbeat docs). Each poll
//! reads at most an [`RxBudget`] per link: a flood cannot hold the loop past its deadline; what
//! is not read waits in the socket buffer, and the kernel drops what does not fit (the loss a
//! flooded radio link would have anyway). Frames arrive here already encoded (and signed) by the
//! core.

use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};
use std::time::Instant;

use super::ingress::RxBudget;

/// Addresses of one UDP link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UdpEndpoint {
    /// Local address to bind (PX4 SITL: 127.0.0.1:18570+i GCS, 14580+i API).
    pub bind: SocketAddr,
    /// Default remote, sent to before and after peers appear (14550 GCS, 14540+i API).
    pub remote: SocketAddr,
}

/// Transmit-side counters of one link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TxStats {
    /// Datagrams sent, per destination (one frame each, or several when coalesced).
    pub datagrams: u64,
    /// Bytes sent.
    pub bytes: u64,
    /// Sends that failed (buffer full, unreachable, ...).
    pub errors: u64,
    /// Receive errors other than "would block".
    pub rx_errors: u64,
}

#[derive(Debug, Clone, Copy)]
struct Peer {
    addr: SocketAddr,
    last_seen_us: u64,
}

/// Largest number of learned peers per link; the oldest is replaced beyond it.
const MAX_PEERS: usize = 8;

/// Largest datagram [`UdpLink::queue_frame`] builds [bytes]: the UDP payload of one Ethernet
/// frame, so that a coalesced datagram never fragments on a real network.
pub const MAX_BATCH_BYTES: usize = 1472;

/// A bound, non-blocking UDP link.
#[derive(Debug)]
pub struct UdpLink {
    socket: UdpSocket,
    remote: SocketAddr,
    peers: Vec<Peer>,
    rx: Vec<u8>,
    /// Frames queued by [`Self::queue_frame`], sent as one datagram by [`Self::send_queued`].
    batch: Vec<u8>,
    stats: TxStats,
}

impl UdpLink {
    /// Bind `ep.bind`, non-blocking.
    pub fn bind(ep: UdpEndpoint) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(ep.bind)?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            remote: ep.remote,
            peers: Vec::new(),
            rx: vec![0; 65_536],
            batch: Vec::with_capacity(MAX_BATCH_BYTES),
            stats: TxStats::default(),
        })
    }

    /// The bound address.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// The default remote.
    pub fn remote(&self) -> SocketAddr {
        self.remote
    }

    /// Learned peers (not including the default remote).
    pub fn peers(&self) -> Vec<SocketAddr> {
        self.peers.iter().map(|p| p.addr).collect()
    }

    /// Counters.
    pub fn stats(&self) -> TxStats {
        self.stats
    }

    /// Read received datagrams, at most `budget`. `handle` gets each datagram and returns
    /// whether it held at least one admitted frame; only then is the sender learned as a peer.
    /// Returns true when reading stopped at the budget with datagrams still waiting.
    pub fn receive(
        &mut self,
        now_us: u64,
        budget: RxBudget,
        mut handle: impl FnMut(&[u8]) -> bool,
    ) -> bool {
        let start = Instant::now();
        for n in 0.. {
            if n >= budget.max_datagrams || (n > 0 && start.elapsed() >= budget.max_time) {
                return self.data_waiting();
            }
            match self.socket.recv_from(&mut self.rx) {
                Ok((n, from)) => {
                    if handle(&self.rx[..n]) {
                        self.learn(from, now_us);
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                // ICMP port-unreachable from an earlier send shows up here on some systems.
                Err(e)
                    if e.kind() == ErrorKind::ConnectionRefused
                        || e.kind() == ErrorKind::ConnectionReset => {}
                Err(_) => {
                    self.stats.rx_errors += 1;
                    break;
                }
            }
        }
        false
    }

    /// Is a datagram waiting (peek, nothing consumed)?
    fn data_waiting(&self) -> bool {
        let mut one = [0u8; 1];
        self.socket.peek_from(&mut one).is_ok()
    }

    fn learn(&mut self, addr: SocketAddr, now_us: u64) {
        if addr == self.remote {
            return;
        }
        if let Some(p) = self.peers.iter_mut().find(|p| p.addr == addr) {
            p.last_seen_us = now_us;
            return;
        }
        if self.peers.len() >= MAX_PEERS
            && let Some(oldest) = self
                .peers
                .iter()
                .enumerate()
                .min_by_key(|(_, p)| p.last_seen_us)
                .map(|(i, _)| i)
        {
            self.peers.swap_remove(oldest);
        }
        self.peers.push(Peer {
            addr,
            last_seen_us: now_us,
        });
    }

    /// Forget peers silent for `timeout_us`.
    pub fn expire(&mut self, now_us: u64, timeout_us: u64) {
        self.peers
            .retain(|p| now_us.saturating_sub(p.last_seen_us) < timeout_us);
    }

    /// Queue one encoded frame for a coalesced datagram (several whole MAVLink frames back to
    /// back, which every MAVLink parser reads as a byte stream); the queue is sent first when
    /// the frame would take it past [`MAX_BATCH_BYTES`].
    pub fn queue_frame(&mut self, frame: &[u8]) {
        if !self.batch.is_empty() && self.batch.len() + frame.len() > MAX_BATCH_BYTES {
            self.send_queued();
        }
        self.batch.extend_from_slice(frame);
    }

    /// Send the frames queued by [`Self::queue_frame`] as one datagram per destination.
    pub fn send_queued(&mut self) {
        if !self.batch.is_empty() {
            let batch = std::mem::take(&mut self.batch);
            self.send_frame(&batch);
            self.batch = batch;
            self.batch.clear();
        }
    }

    /// Send one encoded frame to the default remote and every peer.
    pub fn send_frame(&mut self, frame: &[u8]) {
        let dests = std::iter::once(self.remote).chain(self.peers.iter().map(|p| p.addr));
        for to in dests {
            match self.socket.send_to(frame, to) {
                Ok(n) => {
                    self.stats.datagrams += 1;
                    self.stats.bytes += n as u64;
                }
                Err(_) => self.stats.errors += 1,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn a_poll_reads_at_most_its_budget_and_reports_what_is_left() {
        // Ephemeral 127.0.0.1 ports only (nothing else on the machine can hold them); the
        // default remote is a socket of ours.
        let remote = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut link = UdpLink::bind(UdpEndpoint {
            bind: "127.0.0.1:0".parse().unwrap(),
            remote: remote.local_addr().unwrap(),
        })
        .unwrap();
        let to = link.local_addr().unwrap();
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        // 150 tiny datagrams fit the default socket buffer (~256 do).
        for i in 0..150u16 {
            tx.send_to(&i.to_le_bytes(), to).unwrap();
        }
        let budget = RxBudget {
            max_datagrams: 100,
            max_time: Duration::from_secs(1),
        };
        let mut n = 0;
        assert!(link.receive(0, budget, |_| {
            n += 1;
            false
        }));
        assert_eq!(
            n, 100,
            "stops at the datagram budget, the rest stays queued"
        );
        let mut rest = 0;
        let all = RxBudget {
            max_datagrams: 1000,
            ..budget
        };
        assert!(!link.receive(0, all, |_| {
            rest += 1;
            true
        }));
        assert_eq!(rest, 50, "nothing was lost by deferring");
        assert_eq!(
            link.peers(),
            vec![tx.local_addr().unwrap()],
            "admitted sender learned"
        );
        // The time budget: a handler that takes 2 ms per datagram gets one datagram in 1 ms.
        for i in 0..5u16 {
            tx.send_to(&i.to_le_bytes(), to).unwrap();
        }
        let slow = RxBudget {
            max_datagrams: 1000,
            max_time: Duration::from_millis(1),
        };
        let mut got = 0;
        assert!(link.receive(0, slow, |_| {
            got += 1;
            std::thread::sleep(Duration::from_millis(2));
            false
        }));
        assert_eq!(got, 1);
    }

    #[test]
    fn queued_frames_share_datagrams_up_to_the_mtu_payload() {
        // Ephemeral ports on 127.0.0.1: the receiver is the link's default remote.
        let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
        rx.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        let mut link = UdpLink::bind(UdpEndpoint {
            bind: "127.0.0.1:0".parse().unwrap(),
            remote: rx.local_addr().unwrap(),
        })
        .unwrap();
        // 30 "frames" of 100 bytes, each filled with its index: 14 fit in 1472 bytes.
        for i in 0..30u8 {
            link.queue_frame(&[i; 100]);
        }
        link.send_queued();
        link.send_queued(); // nothing left: sends nothing
        let mut buf = [0u8; 4096];
        let mut sizes = Vec::new();
        let mut bytes = Vec::new();
        for _ in 0..3 {
            let n = rx.recv(&mut buf).unwrap();
            sizes.push(n);
            bytes.extend_from_slice(&buf[..n]);
        }
        assert_eq!(
            sizes,
            vec![1400, 1400, 200],
            "whole frames, never past the limit"
        );
        let order: Vec<u8> = bytes.chunks(100).map(|c| c[0]).collect();
        assert_eq!(
            order,
            (0..30).collect::<Vec<u8>>(),
            "in queue order, none lost"
        );
        rx.set_nonblocking(true).unwrap();
        assert!(rx.recv(&mut buf).is_err(), "no empty datagram");
        assert_eq!(link.stats().datagrams, 3);
        // A frame bigger than the limit goes alone, after what was queued.
        link.queue_frame(&[1; 10]);
        link.queue_frame(&[2; 2000]);
        link.send_queued();
        rx.set_nonblocking(false).unwrap();
        assert_eq!(rx.recv(&mut buf).unwrap(), 10);
        assert_eq!(rx.recv(&mut buf).unwrap(), 2000);
    }
}
