//! Byte transports under the plant link: a TCP client socket or a serial port.
//!
//! The TCP reader blocks in `read` (bounded by the receive timeout). It can spin on
//! non-blocking reads for a while first (a lockstep exchange on loopback takes 48–66 µs when
//! both sides sleep in the kernel and 6–7 µs when the reader spins, DESIGN §8), but that costs
//! two mode switches per read and a core the simulator may need, so the default is no spin
//! ([`super::PlantLinkConfig::spin`]). After a spin the socket is switched back to blocking
//! before the read returns, so the writer (a clone of the same socket) always sees a blocking
//! socket.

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
        /// How long to spin on non-blocking reads before blocking.
        spin: Duration,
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
            Self::Tcp { stream, spin } => {
                if !spin.is_zero() {
                    stream.set_nonblocking(true)?;
                    let start = Instant::now();
                    let got = loop {
                        match stream.read(buf) {
                            Ok(n) => break Some(Ok(n)),
                            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                                if start.elapsed() >= *spin {
                                    break None;
                                }
                                std::hint::spin_loop();
                            }
                            Err(e) => break Some(Err(e)),
                        }
                    };
                    stream.set_nonblocking(false)?;
                    if let Some(result) = got {
                        return result;
                    }
                }
                // Blocking read bounded by SO_RCVTIMEO; its expiry shows up as WouldBlock.
                match stream.read(buf) {
                    Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                        Err(io::Error::from(io::ErrorKind::TimedOut))
                    }
                    other => other,
                }
            }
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
