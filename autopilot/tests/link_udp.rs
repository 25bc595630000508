//! The UDP links on real sockets (127.0.0.1, ephemeral ports only: nothing another process
//! holds can collide with them): unsolicited HEARTBEAT to the default remote, a full parameter
//! download, two peers on one link, telemetry sent after the tick showing its result, and one
//! datagram per message at real time but one per poll when the vehicle clock runs unpaced.
//! PX4's port arithmetic itself ([`LinkConfig::px4_sitl`]) is checked without binding it.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use autopilot::link::wire::{Payload, encode_v2, parse_datagram};
use autopilot::link::{FakeVehicle, GcsServer, LinkConfig, UdpEndpoint};
use autopilot::params::{ParamPersistence, ParamStore};
use mavlink_ext::airball::*;

/// The instance whose system id the links use (1 + 60); its PX4 ports are never bound here.
const INSTANCE: u16 = 60;

fn addr(port: u16) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], port))
}

/// A client socket on an ephemeral 127.0.0.1 port, non-blocking.
fn client() -> UdpSocket {
    let s = UdpSocket::bind(addr(0)).expect("bind client");
    s.set_nonblocking(true).expect("non-blocking");
    s
}

/// Instance 60's link configuration (system id, rates, limits) with both links bound to
/// ephemeral ports and their default remotes at two client sockets of ours, returned with it
/// (API remote, GCS remote). The OS picks the ports atomically at bind, so no other vehicle,
/// test or ground station on the machine can hold them.
fn config() -> (LinkConfig, UdpSocket, UdpSocket) {
    let (api_remote, gcs_remote) = (client(), client());
    let mut cfg = LinkConfig::px4_sitl(INSTANCE);
    cfg.gcs = Some(UdpEndpoint {
        bind: addr(0),
        remote: gcs_remote.local_addr().expect("client address"),
    });
    cfg.api = Some(UdpEndpoint {
        bind: addr(0),
        remote: api_remote.local_addr().expect("client address"),
    });
    (cfg, api_remote, gcs_remote)
}

#[test]
fn px4_sitl_port_arithmetic() {
    // mavlink_compat.md §1.1: GCS link 18570+i → 14550, API link 14580+i → 14540+i, system id
    // 1+i (capped at 250), all on loopback. Checked as values: binding them would collide with
    // any vehicle running on the machine.
    for i in [0u16, 1, 9, 60, 99] {
        let c = LinkConfig::px4_sitl(i);
        let (gcs, api) = (c.gcs.unwrap(), c.api.unwrap());
        assert_eq!(gcs.bind, addr(18570 + i), "instance {i}");
        assert_eq!(gcs.remote, addr(14550), "instance {i}");
        assert_eq!(api.bind, addr(14580 + i), "instance {i}");
        assert_eq!(api.remote, addr(14540 + i), "instance {i}");
        assert_eq!(c.core.system_id, (1 + i) as u8, "instance {i}");
    }
    assert_eq!(LinkConfig::px4_sitl(300).core.system_id, 250);
}

/// Every decodable message waiting on `s`.
fn drain(s: &UdpSocket) -> Vec<(u8, MavMessage)> {
    let mut buf = [0u8; 65_536];
    let mut out = Vec::new();
    while let Ok(n) = s.recv(&mut buf) {
        parse_datagram(&buf[..n], |r| {
            if let Ok(f) = r
                && let Ok(m) = f.decode()
            {
                out.push((f.sys_id, m));
            }
        });
    }
    out
}

fn send(s: &UdpSocket, to: SocketAddr, msg: &MavMessage) {
    let mut buf = Vec::new();
    encode_v2(&mut buf, 0, 255, 190, &Payload::from_message(msg));
    s.send_to(&buf, to).expect("send");
}

/// Wall-clock guard of [`run`]: only for a hang (a broken server never gets `done`); a
/// passing run needs a few hundred polls of the fake clock whatever the machine's load.
const HANG_GUARD: Duration = Duration::from_secs(120);

/// Poll the server on a fake clock (4 ms per tick) until `done`, or [`HANG_GUARD`].
fn run(
    server: &mut GcsServer,
    veh: &mut FakeVehicle,
    now: &mut u64,
    mut done: impl FnMut() -> bool,
) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < HANG_GUARD {
        *now += 4_000;
        server.poll(*now, veh);
        std::thread::sleep(Duration::from_millis(1));
        if done() {
            return true;
        }
    }
    false
}

#[test]
fn unsolicited_heartbeat_param_download_and_two_peers() {
    let (cfg, api_remote, gcs_remote) = config();
    let mut server =
        GcsServer::new(cfg, ParamStore::new(), ParamPersistence::disabled()).expect("bind links");
    let mut veh = FakeVehicle::new();
    let mut now = 0;
    let sysid = (1 + INSTANCE) as u8;

    // 1. Both default remotes get a HEARTBEAT without having sent anything.
    let mut got_api = Vec::new();
    let mut got_gcs = Vec::new();
    assert!(run(&mut server, &mut veh, &mut now, || {
        got_api.extend(drain(&api_remote));
        got_gcs.extend(drain(&gcs_remote));
        let hb = |v: &Vec<(u8, MavMessage)>| {
            v.iter().any(|(s, m)| *s == sysid && matches!(m, MavMessage::HEARTBEAT(h) if h.autopilot == MavAutopilot::MAV_AUTOPILOT_PX4))
        };
        hb(&got_api) && hb(&got_gcs)
    }));

    // 2. PARAM_REQUEST_LIST from the API client: every parameter arrives.
    let n = ParamStore::new().len();
    let api_link = server.local_addr(1).unwrap();
    assert_eq!(api_link.ip(), addr(0).ip());
    assert_ne!(api_link.port(), 0, "bound to the port the OS chose");
    send(
        &api_remote,
        api_link,
        &MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: sysid,
            target_component: 1,
        }),
    );
    let mut indices = std::collections::BTreeSet::new();
    assert!(
        run(&mut server, &mut veh, &mut now, || {
            for (_, m) in drain(&api_remote) {
                if let MavMessage::PARAM_VALUE(v) = m {
                    assert_eq!(usize::from(v.param_count), n);
                    indices.insert(v.param_index);
                }
            }
            indices.len() == n
        }),
        "got {} of {n} parameters",
        indices.len()
    );

    // 3. A second client on the same link (ephemeral port) says hello and gets traffic too,
    //    while the default remote keeps receiving.
    let other = UdpSocket::bind(addr(0)).unwrap();
    other.set_nonblocking(true).unwrap();
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    send(&other, api_link, &hb);
    let (mut other_n, mut remote_n) = (0, 0);
    assert!(
        run(&mut server, &mut veh, &mut now, || {
            other_n += drain(&other)
                .iter()
                .filter(|(_, m)| matches!(m, MavMessage::ATTITUDE(_)))
                .count();
            remote_n += drain(&api_remote)
                .iter()
                .filter(|(_, m)| matches!(m, MavMessage::ATTITUDE(_)))
                .count();
            other_n >= 10 && remote_n >= 10
        }),
        "peer got {other_n}, default remote got {remote_n}"
    );
    assert_eq!(server.peers(1), vec![other.local_addr().unwrap()]);
    assert!(
        !veh.gcs_heartbeats.is_empty(),
        "GCS heartbeat reported to the vehicle"
    );
    // The peer expires after 10 s of (sim-time) silence; the default remote stays.
    for _ in 0..2600 {
        now += 4_000;
        server.poll(now, &mut veh);
    }
    assert!(server.peers(1).is_empty());
    assert_eq!(
        server.remote_addr(1),
        Some(api_remote.local_addr().unwrap())
    );
    let tx = server.tx_stats(1).unwrap();
    assert!(tx.datagrams > 0 && tx.errors == 0, "{tx:?}");
}

/// Frames per datagram waiting on `s`.
fn frames_per_datagram(s: &UdpSocket) -> Vec<usize> {
    let mut buf = [0u8; 65_536];
    let mut out = Vec::new();
    while let Ok(n) = s.recv(&mut buf) {
        let mut k = 0;
        parse_datagram(&buf[..n], |r| k += usize::from(r.is_ok()));
        out.push(k);
    }
    out
}

#[test]
fn transmit_after_the_tick_reports_the_vehicle_as_the_tick_left_it() {
    let (cfg, api_remote, _gcs_remote) = config();
    let mut server =
        GcsServer::new(cfg, ParamStore::new(), ParamPersistence::disabled()).expect("bind");
    let mut veh = FakeVehicle::new();
    let mut now = 0;
    assert!(run(&mut server, &mut veh, &mut now, || !drain(&api_remote)
        .is_empty()));
    // The vehicle loop: links in, the tick changes the vehicle (here: it arms), reply to the
    // simulator, links out. The HEARTBEAT that goes out on the change must show it now.
    now += 4_000;
    server.receive(now, &mut veh);
    veh.snap.armed = true;
    server.transmit(now, &mut veh);
    // No poll follows, so an armed HEARTBEAT can only have left in that one: read until it
    // arrives (disarmed ones from earlier polls may still be queued). The read timeout only
    // ends the wait when it never comes, which is the failure; no sleep decides the result.
    api_remote.set_nonblocking(false).unwrap();
    api_remote
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    let mut buf = [0u8; 65_536];
    let mut armed = false;
    while !armed {
        let Ok(n) = api_remote.recv(&mut buf) else {
            break;
        };
        parse_datagram(&buf[..n], |r| {
            if let Ok(f) = r
                && let Ok(MavMessage::HEARTBEAT(h)) = f.decode()
            {
                armed |= h
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
            }
        });
    }
    assert!(
        armed,
        "the change made by the tick went out in the same poll"
    );
}

#[test]
fn one_datagram_per_message_at_real_time_one_per_poll_when_unpaced() {
    let (cfg, api_remote, _gcs_remote) = config();
    let mut server =
        GcsServer::new(cfg, ParamStore::new(), ParamPersistence::disabled()).expect("bind");
    let mut veh = FakeVehicle::new();
    // Real time: 4 ms of vehicle time per 4 ms of wall time, for 0.3 s.
    let t0 = Instant::now();
    let mut now = 0u64;
    while t0.elapsed() < Duration::from_millis(300) {
        now = t0.elapsed().as_micros() as u64;
        server.poll(now, &mut veh);
        std::thread::sleep(Duration::from_millis(4));
    }
    let paced = frames_per_datagram(&api_remote);
    assert!(
        !paced.is_empty() && paced.iter().all(|&k| k == 1),
        "{paced:?}"
    );
    // Unpaced: polls back to back, each advancing the vehicle clock by 4 ms plus 1000 × the
    // wall time since the previous poll, so that every window the pace watch judges runs at
    // ≥ 1000 × real time even when the scheduler takes the CPU away mid-window (a plain
    // 4 ms per poll would read as "paced" across a long preemption). 150 ms of wall time, three
    // windows, for the verdict to settle; longer on a loaded machine changes nothing.
    let mut last = Instant::now();
    let mut unpaced_poll = |server: &mut GcsServer, veh: &mut FakeVehicle, now: &mut u64| {
        let wall = last.elapsed();
        last = Instant::now();
        *now += 4_000 + 1000 * wall.as_micros() as u64;
        server.poll(*now, veh);
    };
    let t1 = Instant::now();
    while t1.elapsed() < Duration::from_millis(150) {
        unpaced_poll(&mut server, &mut veh, &mut now);
        frames_per_datagram(&api_remote);
    }
    let mut unpaced = Vec::new();
    for _ in 0..250 {
        unpaced_poll(&mut server, &mut veh, &mut now);
        unpaced.extend(frames_per_datagram(&api_remote));
    }
    assert!(
        unpaced.len() <= 250,
        "at most one datagram per poll: {}",
        unpaced.len()
    );
    assert!(
        unpaced.iter().any(|&k| k > 1),
        "frames share datagrams: {unpaced:?}"
    );
}
