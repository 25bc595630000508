//! The two UDP links of a flight: the autopilot's API link (we listen on 14540+i, as MAVSDK's
//! `udpin`, and answer to whoever sent the first datagram) and the simulator's ground truth
//! (19410+i).
//!
//! Each socket has a reader thread blocked in `recv_from` that hands datagrams over a channel,
//! stamped with the wall time they arrived. The flight loop waits on that channel, so it wakes
//! within microseconds of a datagram without spinning: at `--speed-factor max` three busy
//! processes share two cores, and a polling loop would steal the time the simulator and the
//! autopilot need.

use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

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
    /// Arrival [µs since the UNIX epoch].
    pub unix_us: u64,
    /// Sender.
    pub from: SocketAddr,
    /// Bytes.
    pub bytes: Vec<u8>,
}

/// How long a reader blocks before it checks whether to stop.
const READ_TIMEOUT: Duration = Duration::from_millis(50);
/// Largest datagram read (UDP's limit: several frames may share one).
const MAX_DATAGRAM: usize = 65_536;

/// Both links and their reader threads (joined on drop).
pub struct Links {
    api: UdpSocket,
    api_remote: Arc<Mutex<SocketAddr>>,
    rx: Receiver<Datagram>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

fn bind(addr: SocketAddr, what: &str) -> io::Result<UdpSocket> {
    UdpSocket::bind(addr).map_err(|e| {
        io::Error::new(
            e.kind(),
            format!("cannot listen for the {what} on udp {addr}: {e} (another ground station or run on this instance? choose another --instance)"),
        )
    })
}

fn reader(
    socket: UdpSocket,
    source: Source,
    tx: Sender<Datagram>,
    stop: Arc<AtomicBool>,
    api_remote: Option<Arc<Mutex<SocketAddr>>>,
) {
    let mut buf = vec![0u8; MAX_DATAGRAM];
    let mut learned = false;
    while !stop.load(Ordering::Relaxed) {
        match socket.recv_from(&mut buf) {
            Ok((n, from)) => {
                if let (Some(remote), false) = (&api_remote, learned) {
                    // As MAVSDK's udpin: answer where the vehicle speaks from.
                    if let Ok(mut r) = remote.lock() {
                        *r = from;
                    }
                    learned = true;
                }
                let d = Datagram {
                    source,
                    unix_us: unix_time_us(),
                    from,
                    bytes: buf[..n].to_vec(),
                };
                if tx.send(d).is_err() {
                    return;
                }
            }
            // Timeouts let the loop see `stop`; ECONNREFUSED after our own send to a closed
            // port is reported on the next recv and means nothing here.
            Err(_) => continue,
        }
    }
}

impl Links {
    /// Bind both sockets and start the readers. `api_vehicle` is where the API link sends until
    /// the vehicle's first datagram shows its address.
    pub fn open(
        api_listen: SocketAddr,
        api_vehicle: SocketAddr,
        truth_listen: SocketAddr,
    ) -> io::Result<Self> {
        let api = bind(api_listen, "autopilot API link")?;
        let truth = bind(truth_listen, "simulator ground truth")?;
        api.set_read_timeout(Some(READ_TIMEOUT))?;
        truth.set_read_timeout(Some(READ_TIMEOUT))?;
        let (tx, rx) = channel();
        let stop = Arc::new(AtomicBool::new(false));
        let api_remote = Arc::new(Mutex::new(api_vehicle));
        let mut threads = Vec::new();
        {
            let (s, tx, stop, r) = (
                api.try_clone()?,
                tx.clone(),
                stop.clone(),
                api_remote.clone(),
            );
            threads.push(std::thread::spawn(move || {
                reader(s, Source::Api, tx, stop, Some(r));
            }));
        }
        {
            let stop = stop.clone();
            threads.push(std::thread::spawn(move || {
                reader(truth, Source::Truth, tx, stop, None);
            }));
        }
        Ok(Self {
            api,
            api_remote,
            rx,
            stop,
            threads,
        })
    }

    /// Local address of the API socket.
    pub fn api_local_addr(&self) -> io::Result<SocketAddr> {
        self.api.local_addr()
    }

    /// Where API frames go now.
    pub fn api_remote(&self) -> SocketAddr {
        match self.api_remote.lock() {
            Ok(r) => *r,
            Err(poisoned) => *poisoned.into_inner(),
        }
    }

    /// Send bytes on the API link.
    pub fn send_api(&self, bytes: &[u8]) -> io::Result<()> {
        self.api.send_to(bytes, self.api_remote()).map(|_| ())
    }

    /// Next datagram, waiting up to `timeout`; `None` on timeout.
    pub fn recv_timeout(&self, timeout: Duration) -> Option<Datagram> {
        self.rx.recv_timeout(timeout).ok()
    }

    /// Next datagram if one is waiting.
    pub fn try_recv(&self) -> Option<Datagram> {
        self.rx.try_recv().ok()
    }
}

impl Drop for Links {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
