//! Where the plant is: `--sim tcp:HOST:PORT` or `--io serial:DEVICE:BAUD`.

use std::fmt;
use std::net::{SocketAddr, ToSocketAddrs};

/// The default simulator port of instance 0 (PX4 simulator MAVLink API, TCP 4560 + instance).
pub const SIM_BASE_PORT: u16 = 4560;

/// Highest baud rate accepted for a serial plant link (well above any UART in use).
const MAX_BAUD: u32 = 20_000_000;

/// A plant link endpoint, parsed from the command line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PlantSpec {
    /// The simulator's TCP server (the autopilot is the client).
    Tcp {
        /// Host name or address, e.g. `127.0.0.1`.
        host: String,
        /// TCP port, default 4560 + instance.
        port: u16,
    },
    /// An I/O board speaking the same HIL messages over a serial port.
    Serial {
        /// Device path, e.g. `/dev/ttyACM0`.
        device: String,
        /// Baud rate [bit/s].
        baud: u32,
    },
}

/// Why a plant spec string was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SpecError {
    /// The string has no `tcp:` or `serial:` scheme.
    #[error("plant link `{0}`: expected `tcp:HOST:PORT` or `serial:DEVICE:BAUD`")]
    UnknownScheme(String),
    /// `tcp:` without a host or port.
    #[error("plant link `{0}`: expected `tcp:HOST:PORT` (e.g. tcp:127.0.0.1:4560)")]
    MissingPort(String),
    /// The port is not a number in 1..=65535.
    #[error("plant link `{spec}`: port `{port}` is not a number in 1..=65535")]
    BadPort {
        /// The whole spec.
        spec: String,
        /// The offending text.
        port: String,
    },
    /// `serial:` without a device or baud rate.
    #[error("plant link `{0}`: expected `serial:DEVICE:BAUD` (e.g. serial:/dev/ttyACM0:921600)")]
    MissingBaud(String),
    /// The baud rate is not a positive number.
    #[error("plant link `{spec}`: baud rate `{baud}` is not a number in 1..=20000000")]
    BadBaud {
        /// The whole spec.
        spec: String,
        /// The offending text.
        baud: String,
    },
    /// The host is empty.
    #[error("plant link `{0}`: empty host")]
    EmptyHost(String),
    /// The device is empty.
    #[error("plant link `{0}`: empty device")]
    EmptyDevice(String),
}

impl PlantSpec {
    /// The SITL default for an instance: `tcp:127.0.0.1:4560+instance`.
    pub fn default_sim(instance: u16) -> Self {
        Self::Tcp {
            host: "127.0.0.1".to_owned(),
            port: SIM_BASE_PORT.saturating_add(instance),
        }
    }

    /// Parse `tcp:HOST:PORT` or `serial:DEVICE:BAUD`.
    ///
    /// The last `:` separates the port or baud rate, so IPv6 hosts (`tcp:[::1]:4560`) and device
    /// paths with colons parse too.
    pub fn parse(spec: &str) -> Result<Self, SpecError> {
        let owned = || spec.to_owned();
        if let Some(rest) = spec.strip_prefix("tcp:") {
            let (host, port) = rest
                .rsplit_once(':')
                .ok_or_else(|| SpecError::MissingPort(owned()))?;
            let host = host.trim_start_matches('[').trim_end_matches(']');
            if host.is_empty() {
                return Err(SpecError::EmptyHost(owned()));
            }
            let port = match port.parse::<u16>() {
                Ok(p) if p > 0 => p,
                _ => {
                    return Err(SpecError::BadPort {
                        spec: owned(),
                        port: port.to_owned(),
                    });
                }
            };
            Ok(Self::Tcp {
                host: host.to_owned(),
                port,
            })
        } else if let Some(rest) = spec.strip_prefix("serial:") {
            let (device, baud) = rest
                .rsplit_once(':')
                .ok_or_else(|| SpecError::MissingBaud(owned()))?;
            if device.is_empty() {
                return Err(SpecError::EmptyDevice(owned()));
            }
            let baud = match baud.parse::<u32>() {
                Ok(b) if (1..=MAX_BAUD).contains(&b) => b,
                _ => {
                    return Err(SpecError::BadBaud {
                        spec: owned(),
                        baud: baud.to_owned(),
                    });
                }
            };
            Ok(Self::Serial {
                device: device.to_owned(),
                baud,
            })
        } else {
            Err(SpecError::UnknownScheme(owned()))
        }
    }

    /// Resolve a TCP spec to socket addresses (empty for serial).
    pub fn socket_addrs(&self) -> std::io::Result<Vec<SocketAddr>> {
        match self {
            Self::Tcp { host, port } => Ok((host.as_str(), *port).to_socket_addrs()?.collect()),
            Self::Serial { .. } => Ok(Vec::new()),
        }
    }
}

impl std::str::FromStr for PlantSpec {
    type Err = SpecError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse(s)
    }
}

impl fmt::Display for PlantSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Tcp { host, port } if host.contains(':') => write!(f, "tcp:[{host}]:{port}"),
            Self::Tcp { host, port } => write!(f, "tcp:{host}:{port}"),
            Self::Serial { device, baud } => write!(f, "serial:{device}:{baud}"),
        }
    }
}
