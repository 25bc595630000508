//! [`GcsServer`]: the UDP links around the protocol core, polled by the vehicle loop.

use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4};
use std::time::{Duration, Instant};

use super::core::{CoreConfig, GcsCore};
use super::ingress::RxBudget;
use super::outbox::LinkId;
use super::pace::PaceWatch;
use super::streams::LinkKind;
use super::udp::{TxStats, UdpEndpoint, UdpLink};
use super::vehicle::VehicleApi;
use crate::params::{ParamPersistence, ParamStore};

/// Link configuration (Copy).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkConfig {
    /// Protocol settings (system id, limits, timings).
    pub core: CoreConfig,
    /// GCS link (PX4 "normal" rates with SITL overrides); `None` = off.
    pub gcs: Option<UdpEndpoint>,
    /// API/offboard link (PX4 "onboard" rates); `None` = off.
    pub api: Option<UdpEndpoint>,
    /// Drop a learned peer after this much silence [µs, vehicle time] (10 s).
    pub peer_timeout_us: u64,
    /// What one poll reads from each link at most.
    pub rx_budget: RxBudget,
}

fn local(port: u16) -> SocketAddr {
    SocketAddr::V4(SocketAddrV4::new(Ipv4Addr::LOCALHOST, port))
}

impl LinkConfig {
    /// PX4 SITL conventions for instance `i` (mavlink_compat.md §1.1): system id 1 + i; GCS
    /// link 127.0.0.1:18570+i → 127.0.0.1:14550; API link 127.0.0.1:14580+i → 127.0.0.1:14540+i.
    /// (PX4 maps instances above 9 to 14549; Air-Ball keeps 14540+i so instances stay apart.)
    /// Both links bind the loopback address: nothing off the machine reaches the vehicle unless
    /// the binary is told otherwise (`--bind`), as PX4 SITL "does not route packets to external
    /// interfaces by default".
    pub fn px4_sitl(instance: u16) -> Self {
        Self {
            core: CoreConfig {
                system_id: (1 + instance).min(250) as u8,
                ..CoreConfig::default()
            },
            gcs: Some(UdpEndpoint {
                bind: local(18570 + instance),
                remote: local(14550),
            }),
            api: Some(UdpEndpoint {
                bind: local(14580 + instance),
                remote: local(14540 + instance),
            }),
            peer_timeout_us: 10_000_000,
            rx_budget: RxBudget::default(),
        }
    }
}

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
#[error("cannot bind MAVLink {link} link to {addr}: {source}")]
pub struct BindError {
    /// "GCS" or "API".
    pub link: &'static str,
    /// The address.
    pub addr: SocketAddr,
    /// The OS error.
    pub source: std::io::Error,
}

/// The vehicle's MAVLink server: sockets plus [`GcsCore`].
#[derive(Debug)]
pub struct GcsServer {
    cfg: LinkConfig,
    core: GcsCore,
    links: Vec<UdpLink>,
    /// Time spent in the last [`Self::receive`], reported with the next [`Self::transmit`].
    rx_time: Duration,
    /// Whether the vehicle clock outruns the wall clock (frames are then coalesced).
    pace: PaceWatch,
}

impl GcsServer {
    /// Bind the configured links. Link ids: the GCS link is 0 when configured, the API link
    /// follows. Parameters are served from `params` and saved through `persistence`.
    pub fn new(
        cfg: LinkConfig,
        params: ParamStore,
        persistence: ParamPersistence,
    ) -> Result<Self, BindError> {
        let mut links = Vec::new();
        let mut kinds = Vec::new();
        for (ep, kind, name) in [
            (cfg.gcs, LinkKind::Gcs, "GCS"),
            (cfg.api, LinkKind::Onboard, "API"),
        ] {
            let Some(ep) = ep else { continue };
            links.push(UdpLink::bind(ep).map_err(|source| BindError {
                link: name,
                addr: ep.bind,
                source,
            })?);
            kinds.push(kind);
        }
        Ok(Self {
            cfg,
            core: GcsCore::new(cfg.core, &kinds, params, persistence),
            links,
            rx_time: Duration::ZERO,
            pace: PaceWatch::default(),
        })
    }

    /// One poll at vehicle time `now_us`: read every socket up to the ingress budget, handle
    /// each frame, then send the replies and the telemetry that is due.
    pub fn poll(&mut self, now_us: u64, vehicle: &mut dyn VehicleApi) {
        let t0 = Instant::now();
        self.receive_all(now_us, vehicle);
        self.core.finish(now_us, vehicle);
        self.flush();
        self.core.note_poll_time(t0.elapsed());
    }

    /// The ingress half of [`Self::poll`]: read every socket up to the ingress budget and
    /// handle each frame (replies are queued). The control loop calls this before its tick and
    /// [`Self::transmit`] after it has answered the simulator, so that the telemetry's syscalls
    /// run while the simulator computes the next frame instead of inside the lockstep's
    /// critical path.
    pub fn receive(&mut self, now_us: u64, vehicle: &mut dyn VehicleApi) {
        let t0 = Instant::now();
        self.receive_all(now_us, vehicle);
        self.rx_time = t0.elapsed();
    }

    /// The egress half of [`Self::poll`]: the replies queued by [`Self::receive`] and the
    /// telemetry due at `now_us`, from the vehicle as it is now (after the tick).
    pub fn transmit(&mut self, now_us: u64, vehicle: &mut dyn VehicleApi) {
        let t0 = Instant::now();
        self.core.refresh(vehicle);
        self.core.finish(now_us, vehicle);
        self.flush();
        self.core
            .note_poll_time(std::mem::take(&mut self.rx_time) + t0.elapsed());
    }

    fn receive_all(&mut self, now_us: u64, vehicle: &mut dyn VehicleApi) {
        self.pace.observe(now_us);
        self.core.begin(vehicle);
        let core = &mut self.core;
        for (i, link) in self.links.iter_mut().enumerate() {
            let deferred = link.receive(now_us, self.cfg.rx_budget, |dgram| {
                core.receive_datagram(now_us, i, dgram, vehicle)
            });
            if deferred {
                core.note_deferred(i);
            }
            link.expire(now_us, self.cfg.peer_timeout_us);
        }
    }

    /// Send everything queued in the core's outbox (framed and signed by the core): one
    /// datagram per frame, or per link and destination while the clock runs unpaced.
    pub fn flush(&mut self) {
        let links = &mut self.links;
        let coalesce = self.pace.unpaced;
        self.core.drain_frames(|i, frame| {
            if let Some(l) = links.get_mut(i) {
                if coalesce {
                    l.queue_frame(frame);
                } else {
                    l.send_frame(frame);
                }
            }
        });
        for l in links.iter_mut() {
            l.send_queued();
        }
    }

    /// At shutdown: let the save writer finish the accepted changes (up to `timeout` per
    /// write) and queue their acknowledgements. False when a write did not finish.
    pub fn settle_saves(&mut self, vehicle: &mut dyn VehicleApi, timeout: Duration) -> bool {
        self.core.settle_saves(timeout, vehicle)
    }

    /// At shutdown: send what is queued and save the signing timestamp.
    pub fn shutdown(&mut self) -> Result<(), super::signing_store::SigningFileError> {
        self.flush();
        self.core.save_signing()
    }

    /// The protocol core, mutable (e.g. [`GcsCore::set_message_interval`]).
    pub fn core_mut(&mut self) -> &mut GcsCore {
        &mut self.core
    }

    /// The protocol core (parameters, missions, counters).
    pub fn core(&self) -> &GcsCore {
        &self.core
    }

    /// Live parameter values.
    pub fn params(&self) -> &ParamStore {
        self.core.params()
    }

    /// The configuration.
    pub fn config(&self) -> &LinkConfig {
        &self.cfg
    }

    /// Bound address of a link.
    pub fn local_addr(&self, link: LinkId) -> Option<SocketAddr> {
        self.links.get(link).and_then(|l| l.local_addr().ok())
    }

    /// Default remote of a link.
    pub fn remote_addr(&self, link: LinkId) -> Option<SocketAddr> {
        self.links.get(link).map(UdpLink::remote)
    }

    /// Learned peers of a link.
    pub fn peers(&self, link: LinkId) -> Vec<SocketAddr> {
        self.links.get(link).map(UdpLink::peers).unwrap_or_default()
    }

    /// Transmit counters of a link.
    pub fn tx_stats(&self, link: LinkId) -> Option<TxStats> {
        self.links.get(link).map(UdpLink::stats)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sitl_links_bind_loopback_by_default() {
        for i in [0, 7, 99] {
            let c = LinkConfig::px4_sitl(i);
            for ep in [c.gcs, c.api].into_iter().flatten() {
                assert!(ep.bind.ip().is_loopback(), "{ep:?}");
                assert!(ep.remote.ip().is_loopback(), "{ep:?}");
            }
        }
    }
}
