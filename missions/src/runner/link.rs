//! The two UDP links of a flight: the autopilot's API link (we listen on 14540+i, as MAVSDK's
//! `udpin`, and answer to whoever sent the first datagram) and the simulator's ground truth
//! (19410+i).
//!
//! Both sockets are non-blocking and read by the flight loop itself, which sleeps in `poll(2)`
//! on the two of them when nothing is waiting. It wakes within microseconds of a datagram
//! without spinning (at `--speed-factor max` three busy processes share two cores, and a
//! polling loop would steal the time the simulator and the autopilot need), and without the
//! reader threads and channel an earlier version used: those cost two wake-ups per datagram
//! instead of one, at several hundred datagrams per second of sim time.

use std::cell::{Cell, RefCell};
use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsFd;
use std::time::Duration;

use nix::poll::{PollFd, PollFlags, PollTimeout, poll};

use super::tlog::unix_time_us;

/// Which link a datagram came on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// The autopilot's API link.
    Api,
    /// The simulator's ground truth.
    Truth,
}

/// One received datagram.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Datagram {
    /// Link.
    pub source: Source,
    /// Arrival [µs since the UNIX epoch] (when it was read).
    pub unix_us: u64,
    /// Sender.
    pub from: SocketAddr,
    /// Bytes.
    pub bytes: Vec<u8>,
}

/// Largest datagram read (UDP's limit: several frames may share one).
const MAX_DATAGRAM: usize = 65_536;

/// Both links, read from the caller's thread.
pub struct Links {
    api: UdpSocket,
    truth: UdpSocket,
    api_remote: Cell<SocketAddr>,
    learned: Cell<bool>,
    /// Which socket is read first next time, so that a flood on one cannot starve the other.
    truth_first: Cell<bool>,
    buf: RefCell<Box<[u8]>>,
}

fn bind(addr: SocketAddr, what: &str) -> io::Result<UdpSocket> {
    let s = UdpSocket::bind(addr).map_err(|e| {
        io::Error::new(
            e.kind(),
            format!("cannot listen for the {what} on udp {addr}: {e} (another ground station or run on this instance? choose another --instance)"),
        )
    })?;
    s.set_nonblocking(true)?;
    Ok(s)
}

impl Links {
    /// Bind both sockets. `api_vehicle` is where the API link sends until the vehicle's first
    /// datagram shows its address.
    pub fn open(
        api_listen: SocketAddr,
        api_vehicle: SocketAddr,
        truth_listen: SocketAddr,
    ) -> io::Result<Self> {
        Ok(Self {
            api: bind(api_listen, "autopilot API link")?,
            truth: bind(truth_listen, "simulator ground truth")?,
            api_remote: Cell::new(api_vehicle),
            learned: Cell::new(false),
            truth_first: Cell::new(false),
            buf: RefCell::new(vec![0u8; MAX_DATAGRAM].into_boxed_slice()),
        })
    }

    /// Local address of the API socket.
    pub fn api_local_addr(&self) -> io::Result<SocketAddr> {
        self.api.local_addr()
    }

    /// Local address of the ground-truth socket.
    pub fn truth_local_addr(&self) -> io::Result<SocketAddr> {
        self.truth.local_addr()
    }

    /// Where API frames go now.
    pub fn api_remote(&self) -> SocketAddr {
        self.api_remote.get()
    }

    /// Send bytes on the API link.
    pub fn send_api(&self, bytes: &[u8]) -> io::Result<()> {
        self.api.send_to(bytes, self.api_remote()).map(|_| ())
    }

    /// One non-blocking read of `source`'s socket.
    fn read(&self, source: Source) -> Option<Datagram> {
        let socket = match source {
            Source::Api => &self.api,
            Source::Truth => &self.truth,
        };
        let mut buf = self.buf.borrow_mut();
        loop {
            match socket.recv_from(&mut buf) {
                Ok((n, from)) => {
                    if source == Source::Api && !self.learned.get() {
                        // As MAVSDK's udpin: answer where the vehicle speaks from.
                        self.api_remote.set(from);
                        self.learned.set(true);
                    }
                    return Some(Datagram {
                        source,
                        unix_us: unix_time_us(),
                        from,
                        bytes: buf[..n].to_vec(),
                    });
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                // WouldBlock: nothing waiting. ECONNREFUSED after our own send to a closed port
                // is reported on a later recv and means nothing here; other errors would only
                // repeat, and the flight's stall timeout reports a dead link.
                Err(_) => return None,
            }
        }
    }

    /// Next datagram if one is waiting.
    pub fn try_recv(&self) -> Option<Datagram> {
        let order = if self.truth_first.get() {
            [Source::Truth, Source::Api]
        } else {
            [Source::Api, Source::Truth]
        };
        self.truth_first.set(!self.truth_first.get());
        order.into_iter().find_map(|s| self.read(s))
    }

    /// Next datagram, waiting up to `timeout` (millisecond resolution, at least 1 ms when not
    /// zero); `None` on timeout.
    pub fn recv_timeout(&self, timeout: Duration) -> Option<Datagram> {
        if let Some(d) = self.try_recv() {
            return Some(d);
        }
        if timeout.is_zero() {
            return None;
        }
        let ms = u16::try_from(timeout.as_millis().max(1)).unwrap_or(u16::MAX);
        let mut fds = [
            PollFd::new(self.api.as_fd(), PollFlags::POLLIN),
            PollFd::new(self.truth.as_fd(), PollFlags::POLLIN),
        ];
        match poll(&mut fds, PollTimeout::from(ms)) {
            Ok(n) if n > 0 => self.try_recv(),
            // Timeout, or EINTR (a signal: the caller's check sees it).
            _ => None,
        }
    }
}
