//! Byte transports under the plant link: a TCP client socket or a serial port.
//!
//! The TCP reader can spin before it blocks. A lockstep exchange on loopback takes 48–66 µs
//! when both sides sleep in the kernel and 6–7 µs when the reader spins (DESIGN §8): on a
//! virtual machine most of a round trip is the sleeping side's wake-up. The spin is adaptive,
//! like an adaptive mutex: the reader spins (non-blocking `recv`, the socket's mode is never
//! switched) only while the last wait ended within the spin budget, i.e. while the simulator
//! runs unpaced; when frames come at a paced 4 ms it blocks at once and burns nothing.

use std::io::{self, Read, Write};
use std::net::TcpStream;
use std::thread;
use std::time::{Duration, Instant};

use serialport::TTYPort;

use super::PlantError;
use super::spec::PlantSpec;

/// Serial read timeout used when the link has none: long, but finite for the poll call.
const SERIAL_FOREVER: Duration = Duration::from_secs(24 * 3600);

/// The read half of a plant transport.
pub(crate) enum LinkReader {
    /// TCP, with an optional spin before blocking.
    Tcp {
        /// The socket (a clone of the writer's).
        stream: TcpStream,
        /// How long to spin on non-blocking reads before blocking (zero: never spin).
        spin: Duration,
        /// The last wait ended within `spin`: spin first on the next read.
        spin_next: bool,
    },
    /// A serial port (its timeout is the read timeout).
    Serial(TTYPort),
}

/// The write half of a plant transport.
pub(crate) enum LinkWriter {
    /// TCP socket.
    Tcp(TcpStream),
    /// Serial port.
    Serial(TTYPort),
}

impl Read for LinkReader {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match self {
            Self::Serial(port) => port.read(buf),
            Self::Tcp {
                stream,
                spin,
                spin_next,
            } => {
                if *spin_next {
                    if let Some(got) = spin_read(stream, buf, *spin) {
                        return got;
                    }
                    *spin_next = false;
                }
                // Blocking read bounded by SO_RCVTIMEO; its expiry shows up as WouldBlock.
                let start = Instant::now();
                match stream.read(buf) {
                    Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                        Err(io::Error::from(io::ErrorKind::TimedOut))
                    }
                    other => {
                        *spin_next = !spin.is_zero() && start.elapsed() <= *spin;
                        other
                    }
                }
            }
        }
    }
}

/// Non-blocking reads of `stream` for at most `spin`; `None` when nothing came.
fn spin_read(stream: &TcpStream, buf: &mut [u8], spin: Duration) -> Option<io::Result<usize>> {
    use nix::sys::socket::{MsgFlags, recv};
    use std::os::fd::AsRawFd;
    let start = Instant::now();
    loop {
        match recv(stream.as_raw_fd(), buf, MsgFlags::MSG_DONTWAIT) {
            Ok(n) => return Some(Ok(n)),
            Err(nix::errno::Errno::EAGAIN | nix::errno::Errno::EINTR) => {
                if start.elapsed() >= spin {
                    return None;
                }
                std::hint::spin_loop();
            }
            Err(e) => return Some(Err(io::Error::from(e))),
        }
    }
}

impl Write for LinkWriter {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        match self {
            Self::Tcp(s) => s.write(buf),
            Self::Serial(p) => p.write(buf),
        }
    }

    fn flush(&mut self) -> io::Result<()> {
        match self {
            Self::Tcp(s) => s.flush(),
            // The bytes are in the kernel's queue once written; `tcdrain` (the port's flush)
            // would wait for the UART to shift them out and add a frame time of latency.
            Self::Serial(_) => Ok(()),
        }
    }
}

/// How to open a transport.
#[derive(Debug, Clone, Copy)]
pub(crate) struct OpenOptions {
    /// Give up connecting after this long (None: retry forever).
    pub connect_timeout: Option<Duration>,
    /// Pause between connection attempts.
    pub connect_retry: Duration,
    /// Read timeout (None: block forever).
    pub recv_timeout: Option<Duration>,
    /// Spin before blocking on TCP reads.
    pub spin: Duration,
}

/// Split a connected TCP stream into the link halves (TCP_NODELAY, read timeout).
pub(crate) fn tcp_halves(
    stream: TcpStream,
    opts: &OpenOptions,
) -> io::Result<(LinkReader, LinkWriter)> {
    stream.set_nodelay(true)?;
    stream.set_read_timeout(opts.recv_timeout.filter(|d| !d.is_zero()))?;
    let reader = stream.try_clone()?;
    Ok((
        LinkReader::Tcp {
            stream: reader,
            spin: opts.spin,
            spin_next: !opts.spin.is_zero(),
        },
        LinkWriter::Tcp(stream),
    ))
}

/// Split an open serial port into the link halves.
pub(crate) fn serial_halves(
    mut port: TTYPort,
    opts: &OpenOptions,
) -> Result<(LinkReader, LinkWriter), serialport::Error> {
    use serialport::SerialPort;
    port.set_timeout(opts.recv_timeout.unwrap_or(SERIAL_FOREVER))?;
    let reader = port.try_clone_native()?;
    Ok((LinkReader::Serial(reader), LinkWriter::Serial(port)))
}

/// Open the transport a spec names: TCP connects as a client, retrying every
/// `connect_retry` until the simulator listens or `connect_timeout` passes.
pub(crate) fn open(
    spec: &PlantSpec,
    opts: &OpenOptions,
) -> Result<(LinkReader, LinkWriter), PlantError> {
    match spec {
        PlantSpec::Tcp { .. } => {
            let start = Instant::now();
            loop {
                let addrs = spec.socket_addrs().map_err(|e| PlantError::Connect {
                    spec: spec.to_string(),
                    reason: e.to_string(),
                })?;
                let mut last_err = None;
                for addr in &addrs {
                    match TcpStream::connect(addr) {
                        Ok(stream) => {
                            return tcp_halves(stream, opts).map_err(|e| PlantError::Connect {
                                spec: spec.to_string(),
                                reason: e.to_string(),
                            });
                        }
                        Err(e) => last_err = Some(e),
                    }
                }
                if let Some(limit) = opts.connect_timeout
                    && start.elapsed() >= limit
                {
                    return Err(PlantError::ConnectTimeout {
                        spec: spec.to_string(),
                        waited: start.elapsed(),
                        reason: last_err.map_or_else(|| "no address".to_owned(), |e| e.to_string()),
                    });
                }
                thread::sleep(opts.connect_retry);
            }
        }
        PlantSpec::Serial { device, baud } => {
            let port = serialport::new(device.as_str(), *baud)
                .timeout(opts.recv_timeout.unwrap_or(SERIAL_FOREVER))
                .open_native()
                .map_err(|e| PlantError::Connect {
                    spec: spec.to_string(),
                    reason: e.to_string(),
                })?;
            serial_halves(port, opts).map_err(|e| PlantError::Connect {
                spec: spec.to_string(),
                reason: e.to_string(),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::TcpListener;

    fn pair(spin: Duration) -> (LinkReader, TcpStream) {
        // An ephemeral port on 127.0.0.1.
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let client = TcpStream::connect(listener.local_addr().unwrap()).unwrap();
        let (server, _) = listener.accept().unwrap();
        let opts = OpenOptions {
            connect_timeout: None,
            connect_retry: Duration::from_millis(10),
            recv_timeout: Some(Duration::from_secs(5)),
            spin,
        };
        let (reader, _writer) = tcp_halves(client, &opts).unwrap();
        (reader, server)
    }

    fn spins_next(r: &LinkReader) -> bool {
        match r {
            LinkReader::Tcp { spin_next, .. } => *spin_next,
            LinkReader::Serial(_) => false,
        }
    }

    #[test]
    fn the_reader_spins_only_while_waits_are_short() {
        let (mut reader, mut peer) = pair(Duration::from_millis(20));
        let mut buf = [0u8; 16];
        assert!(spins_next(&reader), "a configured spin starts on");
        // Data already there: the spin's non-blocking read takes it.
        peer.write_all(b"abc").unwrap();
        std::thread::sleep(Duration::from_millis(5));
        assert_eq!(reader.read(&mut buf).unwrap(), 3);
        assert_eq!(&buf[..3], b"abc");
        assert!(spins_next(&reader));
        // A long wait (paced frames): the spin runs out, the blocking read gets the bytes, and
        // the next read blocks at once.
        let late = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(150));
            peer.write_all(b"late").unwrap();
            peer
        });
        assert_eq!(reader.read(&mut buf).unwrap(), 4);
        assert_eq!(&buf[..4], b"late");
        assert!(
            !spins_next(&reader),
            "a wait longer than the spin turns it off"
        );
        // A short blocking wait turns it back on.
        let mut peer = late.join().unwrap();
        peer.write_all(b"x").unwrap();
        assert_eq!(reader.read(&mut buf).unwrap(), 1);
        assert!(spins_next(&reader));
        // End of stream reads as 0 on either path.
        drop(peer);
        assert_eq!(reader.read(&mut buf).unwrap(), 0);
    }

    #[test]
    fn without_a_spin_the_reader_always_blocks() {
        let (mut reader, mut peer) = pair(Duration::ZERO);
        assert!(!spins_next(&reader));
        peer.write_all(b"ab").unwrap();
        let mut buf = [0u8; 4];
        assert_eq!(reader.read(&mut buf).unwrap(), 2);
        assert!(!spins_next(&reader));
    }
}
